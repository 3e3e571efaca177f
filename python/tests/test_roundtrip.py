"""shearbox's Python reader against what the Rust binary wrote (see conftest.py)."""

import math
import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import shearbox


@pytest.fixture(scope="module")
def log(log_path):
    return shearbox.open_log(log_path)


@pytest.fixture(scope="module")
def states(log):
    return list(log.states())


def bits(a):
    """The float64 values' bit patterns, so that equality is to the last bit (and -0.0 != 0.0)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def cut(src, dst, fraction):
    data = open(src, "rb").read()
    with open(dst, "wb") as f:
        f.write(data[: int(len(data) * fraction)])
    return dst


# -- metadata ---------------------------------------------------------------------------------


def test_metadata_records_the_scenario_and_the_logging_settings(log):
    m = log.metadata
    assert log.complete
    assert m["seed"] == 1
    assert m["state_every"] == 100
    assert m["collisions"] is True
    assert m["state_layout"] == "shearbox.State v2"
    assert isinstance(m["version"], str) and m["version"]
    assert m["scenario"].lstrip().startswith("(")
    fields = m["scenario_fields"]
    assert fields["method"] == "MD"
    assert fields["particles"] == 200
    assert fields["measure"] == 5.0
    assert fields["drag_time"] == 10.0
    assert log.end is not None
    assert log.end["partial"] is False
    assert log.end["error"] == ""
    assert log.end["time"] == fields["warmup"] + fields["measure"]


# -- /state -----------------------------------------------------------------------------------


def test_states_equal_the_export_csv_to_the_last_bit(log, states, states_csv):
    csv = shearbox.read_csv_exact(states_csv)
    assert list(csv.columns) == ["t", "particle", "x", "y", "z", "cx", "cy", "cz"]
    n = log.metadata["scenario_fields"]["particles"]
    assert len(csv) == n * len(states)
    table = csv.to_numpy(dtype=np.float64).reshape(len(states), n, 8)
    for k, (t, array) in enumerate(states):
        assert array.shape == (n, 6) and array.dtype == np.float64
        rows = table[k]
        assert np.array_equal(bits(rows[:, 0]), bits(np.full(n, t))), f"state {k}: time"
        assert np.array_equal(rows[:, 1], np.arange(n)), f"state {k}: particle order"
        assert np.array_equal(bits(rows[:, 2:]), bits(array)), f"state {k} at t = {t}"


def test_number_and_times_of_states_match(log, states, states_csv):
    times = shearbox.read_csv_exact(states_csv)["t"].drop_duplicates()
    assert len(states) == log.message_counts["/state"] == len(times)
    assert np.array_equal(bits([t for t, _ in states]), bits(times.to_numpy()))
    assert states[0][0] == 0.0
    assert states[-1][0] == log.end["time"]
    assert all(a < b for (a, _), (b, _) in zip(states, states[1:]))


def test_frames_carry_the_header_fields(log):
    frames = list(log.frames())
    side = frames[0].box_side
    # phi = N (4/3) pi a^3 / L^3 with a = 1.
    n = log.metadata["scenario_fields"]["particles"]
    phi = log.metadata["scenario_fields"]["volume_fraction"]
    assert side == pytest.approx((n * 4.0 / 3.0 * math.pi / phi) ** (1.0 / 3.0))
    for f in frames:
        assert f.box_side == side
        assert f.shear_rate == 1.0
        assert 0.0 <= f.offset < side
        assert f.origin == 0.0
        assert np.all(np.abs(f.particles[:, :3]) <= side / 2)
    assert [f.collisions for f in frames] == sorted(f.collisions for f in frames)
    assert frames[-1].collisions == log.end["collisions"]
    assert frames[-1].events == log.end["events"]


def test_state_decoding_matches_an_independent_struct_decode(log_path, states):
    with open(log_path, "rb") as f:
        for k, (_, _, msg) in enumerate(make_reader(f).iter_messages(topics=["/state"])):
            magic, version, t, _, _, _, _, _, n = struct.unpack_from("<4sIddddQQQ", msg.data, 0)
            assert (magic, version) == (b"SBST", 2)
            assert len(msg.data) == 248 + 152 * n
            values = struct.unpack_from(f"<{6 * n}d", msg.data, 64)
            assert states[k][0] == t
            assert np.array_equal(bits(states[k][1].ravel()), bits(values))
            if k == 3:
                break


# -- /collisions ------------------------------------------------------------------------------


def test_collisions_count_equals_the_end_record(log, states):
    c = log.collisions()
    assert c.dtype.names == ("t", "i", "j", "dp", "image")
    assert c["dp"].shape == (len(c), 3) and c["image"].shape == (len(c), 3)
    assert len(c) == log.end["collisions"] == log.message_counts["/collisions"]
    assert len(c) > 0
    n = states[0][1].shape[0]
    assert np.all(np.diff(c["t"]) >= 0)
    assert np.all(c["i"] != c["j"])
    assert np.all((c["i"] < n) & (c["j"] < n))
    assert np.all(np.abs(c["image"]) <= 1)
    assert np.all(np.isfinite(c["dp"]))


def test_collisions_decode_at_their_documented_offsets(log, log_path):
    c = log.collisions()
    with open(log_path, "rb") as f:
        for k, (_, _, msg) in enumerate(make_reader(f).iter_messages(topics=["/collisions"])):
            t, i, j, dpx, dpy, dpz, nx, ny, nz = struct.unpack("<dII3d3i", msg.data)
            assert c["t"][k] == t and c["i"][k] == i and c["j"][k] == j
            assert np.array_equal(bits(c["dp"][k]), bits([dpx, dpy, dpz]))
            assert list(c["image"][k]) == [nx, ny, nz]
            if k == 200:
                break


def test_collisions_between_states_match_the_state_counters(log):
    c = log.collisions()
    for f in log.frames():
        # A state counts the collisions logged before it: the first f.collisions messages.
        if f.collisions > 0:
            assert c["t"][f.collisions - 1] <= f.t
        if f.collisions < len(c):
            assert c["t"][f.collisions] >= f.t


# -- /observables -----------------------------------------------------------------------------


def test_observables_equal_the_timeseries_bins(log, run_dir):
    obs = log.observables()
    _, ts = shearbox.load_run(run_dir)
    assert len(obs) == len(ts) == log.message_counts["/observables"]
    assert list(obs["warmup"]) == list(ts["phase"] == "warmup")
    pairs = {"t0": "t0", "t": "t1"}
    for c in ["temperature", "p_xx", "p_yy", "p_zz", "p_xy", "collision_rate",
              "kinetic_energy", "energy_residual"]:
        pairs[c] = c
    for mine, theirs in pairs.items():
        assert np.array_equal(bits(obs[mine]), bits(ts[theirs])), mine


def test_observables_exact_column_holds_the_bin_sums(log):
    obs = log.observables(exact=True)
    first = obs["exact"].iloc[0]
    assert isinstance(first, dict) and "bin" in first


# -- result files -----------------------------------------------------------------------------


def test_load_run(run_dir, log):
    summary, ts = shearbox.load_run(run_dir)
    assert isinstance(summary, dict)
    assert summary["seed"] == 1
    assert summary["collisions"] == log.end["collisions"]
    assert summary["energy_balance"] == log.end["energy_balance"]
    assert {"phase", "t0", "t1", "temperature", "p_xy"} <= set(ts.columns)
    assert ts["t1"].iloc[-1] == log.end["time"]
    with pytest.raises(FileNotFoundError):
        shearbox.load_run(run_dir + "/no-such-folder")


def test_load_sweep(sweep_dir):
    sweep = shearbox.load_sweep(sweep_dir)
    assert len(sweep) == 2
    assert sorted(sweep["drag_time"]) == [5.0, 10.0]
    assert {"temperature", "temperature_stderr", "collisions", "state"} <= set(sweep.columns)
    assert sweep["temperature"].dtype == np.float64
    assert np.all(sweep["temperature"] > 0)


# -- bad files --------------------------------------------------------------------------------


@pytest.mark.parametrize("fraction", [0.5, 0.8, 0.99])
def test_a_truncated_log_raises_truncated_log(log_path, tmp_path, fraction):
    short = cut(log_path, tmp_path / "short.mcap", fraction)
    with pytest.raises(shearbox.TruncatedLog) as e:
        shearbox.open_log(short)
    assert isinstance(e.value, shearbox.LogError)
    assert "\n" not in str(e.value)
    assert str(short) in str(e.value)
    assert "complete_chunks_only" in str(e.value)


def test_complete_chunks_only_reads_what_is_complete(log_path, tmp_path, log, states):
    short = cut(log_path, tmp_path / "short.mcap", 0.6)
    partial = shearbox.open_log(short, complete_chunks_only=True)
    assert not partial.complete
    assert partial.metadata["seed"] == 1
    assert partial.end is None
    got = list(partial.states())
    assert 0 < len(got) < len(states)
    for (t, a), (u, b) in zip(got, states):
        assert t == u and np.array_equal(bits(a), bits(b))
    assert partial.truncation
    c, full = partial.collisions(), log.collisions()
    assert 0 < len(c) < len(full)
    assert c.tobytes() == full[: len(c)].tobytes()
    obs = partial.observables()
    assert 0 < len(obs) < len(log.observables())


def test_a_whole_log_opened_with_complete_chunks_only_reads_everything(log_path, states):
    log = shearbox.open_log(log_path, complete_chunks_only=True)
    assert log.complete and log.truncation is None
    assert len(list(log.states())) == len(states)


def test_a_file_that_is_not_mcap_raises_not_a_shearbox_log(tmp_path, run_dir):
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a log\n")
    for path in [text, run_dir + "/timeseries.csv", run_dir + "/summary.json"]:
        with pytest.raises(shearbox.NotAShearboxLog) as e:
            shearbox.open_log(path)
        assert "not an MCAP file" in str(e.value) and "\n" not in str(e.value)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(shearbox.NotAShearboxLog):
        shearbox.open_log(empty)


def test_a_missing_file_raises_missing_log(tmp_path):
    with pytest.raises(shearbox.MissingLog) as e:
        shearbox.open_log(tmp_path / "nothing.mcap")
    assert isinstance(e.value, FileNotFoundError)


def write_mcap(path, metadata=None, state=None, collisions=False):
    """A small MCAP file written with the official writer."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="test", library="test")
        if metadata is not None:
            w.add_metadata("shearbox", metadata)
        if state is not None:
            sid = w.register_schema("shearbox.State", "shearbox.le", b"layout")
            ch = w.register_channel("/state", "shearbox.le", sid)
            w.add_message(ch, log_time=0, data=state, publish_time=0)
        if collisions:
            cid = w.register_schema("shearbox.Collision", "shearbox.le", b"layout")
            w.register_channel("/collisions", "shearbox.le", cid)
        w.finish()
    return path


def test_a_foreign_mcap_raises_not_a_shearbox_log(tmp_path):
    with pytest.raises(shearbox.NotAShearboxLog, match="no \"shearbox\" metadata"):
        shearbox.open_log(write_mcap(tmp_path / "foreign.mcap"))
    with pytest.raises(shearbox.NotAShearboxLog, match="no /state channel"):
        shearbox.open_log(write_mcap(tmp_path / "nostate.mcap", metadata={"seed": "1"}))


def synthetic_state(values, t=1.5, n=2):
    """A shearbox.State v2 message laid out by hand from the schema text."""
    head = struct.pack("<4sIddddQQQ", b"SBST", 2, t, 0.25, 30.0, 1.0, 7, 11, n)
    body = struct.pack(f"<{6 * n}d", *values)
    engine = struct.pack("<d", 0.5) + bytes(184 - 8 + 104 * n)
    return head + body + engine


def test_a_hand_laid_state_decodes_bit_for_bit(tmp_path):
    values = [1.0, -0.0, 5e-324, -1e300, math.pi, 2.0 ** -1074,
              -3.5, float("inf"), 1e-300, 7.0, -7.0, 0.1]
    path = write_mcap(tmp_path / "hand.mcap", metadata={"seed": "3"},
                      state=synthetic_state(values), collisions=True)
    log = shearbox.open_log(path)
    assert log.metadata["seed"] == 3 and log.end is None
    (f,) = list(log.frames())
    assert (f.t, f.offset, f.box_side, f.shear_rate, f.collisions, f.events, f.origin) == (
        1.5, 0.25, 30.0, 1.0, 7, 11, 0.5)
    assert np.array_equal(bits(f.particles.ravel()), bits(values))
    assert log.collisions().shape == (0,)


def test_a_state_of_the_wrong_length_or_version_is_an_error(tmp_path):
    good = synthetic_state([0.0] * 12)
    cases = [
        (good[:-1], shearbox.CorruptLog, "instead of"),
        (b"XBST" + good[4:], shearbox.CorruptLog, "no SBST header"),
        (good[:4] + struct.pack("<I", 3) + good[8:], shearbox.UnsupportedLayout, "version 3"),
    ]
    for k, (data, error, text) in enumerate(cases):
        path = write_mcap(tmp_path / f"bad{k}.mcap", metadata={}, state=data)
        with pytest.raises(error, match=text):
            list(shearbox.open_log(path).states())


def test_a_log_without_collisions_raises_missing_channel(tmp_path):
    path = write_mcap(tmp_path / "nocoll.mcap", metadata={}, state=synthetic_state([0.0] * 12))
    with pytest.raises(shearbox.MissingChannel, match="/collisions"):
        shearbox.open_log(path).collisions()


def test_a_damaged_chunk_raises_corrupt_log(log_path, tmp_path):
    data = bytearray(open(log_path, "rb").read())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    bad = tmp_path / "damaged.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(shearbox.CorruptLog) as e:
        list(shearbox.open_log(bad).states())
    assert "\n" not in str(e.value)
