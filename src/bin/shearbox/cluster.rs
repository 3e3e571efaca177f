//! `shearbox slurm sweep|critical`: the batch scripts of a job array and its collect job.

use shearbox::app::ignition::spec::Spec;
use shearbox::app::slurm;
use shearbox::app::sweep::Sweep;

use super::args::{Job, SlurmCommand};
use super::{Failure, shown, user_error};

/// Write (and with `--submit`, submit) the scripts of `what`.
pub fn slurm(what: SlurmCommand) -> Result<(), Failure> {
    // The file is read first, so that a mistake in it is found here and not on the cluster.
    let (work, file, out, job) = match what {
        SlurmCommand::Sweep { sweep, out, job } => {
            Sweep::load(&sweep).map_err(user_error)?;
            (slurm::Work::Sweep, sweep, out, job)
        }
        SlurmCommand::Critical { protocol, out, job } => {
            Spec::load(&protocol).map_err(user_error)?;
            (slurm::Work::Critical, protocol, out, job)
        }
    };
    let Job {
        tasks,
        cpus_per_task,
        time,
        partition,
        submit,
    } = job;
    let request = slurm::Request {
        tasks,
        cpus_per_task,
        time,
        partition,
    };
    let binary = std::env::current_exe().map_err(user_error)?;
    let (file, out) = (slurm::absolute(&file), slurm::absolute(&out));
    let scripts = slurm::scripts(&binary, work, &file, &out, &request).map_err(user_error)?;
    let paths = slurm::write_scripts(&out, &scripts).map_err(user_error)?;
    eprintln!("wrote {}", shown(&paths));
    if submit {
        let (array, collect) = slurm::submit(&paths[0], &paths[1]).map_err(user_error)?;
        println!("{array} {collect}");
        eprintln!("submitted: array job {array} ({tasks} tasks), collect job {collect} after it");
    } else {
        eprintln!(
            "submit with: jobid=$(sbatch --parsable {}) && sbatch --dependency=afterany:$jobid {}",
            paths[0].display(),
            paths[1].display()
        );
    }
    Ok(())
}
