//! Whether this process was started by an MPI launcher (mpirun, mpiexec, srun), and the
//! refusal of a launch that would not be decomposed: every process would compute the whole
//! scene and write the same files.

/// The number of processes the launcher started, from the environment it sets
/// (`OMPI_COMM_WORLD_SIZE` for OpenMPI's mpirun, `PMI_SIZE` for MPICH's and Slurm's PMI);
/// `None` when no launcher started this process.
pub fn launched_ranks() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"]
        .iter()
        .find_map(|var| std::env::var(var).ok()?.trim().parse().ok())
}

/// Refuses `command` when several processes were launched and this build would not split
/// the scene between them (`decomposes`: built with the `mpi` feature and the command is
/// `run`).
pub fn refuse_undecomposed(command: &str, decomposes: bool) -> anyhow::Result<()> {
    let Some(ranks) = launched_ranks().filter(|&n| n > 1) else {
        return Ok(());
    };
    if !cfg!(feature = "mpi") {
        anyhow::bail!(
            "started as one of {ranks} MPI processes, but this droplet was built without the \
             `mpi` feature, so every process would compute the whole scene: build it with \
             `cargo build --release -p droplet-cli --features mpi` (docs/mpi.md), or run it \
             without mpirun"
        );
    }
    if !decomposes {
        anyhow::bail!(
            "started as one of {ranks} MPI processes, but only `droplet run` is decomposed \
             across processes: run `droplet {command}` without mpirun"
        );
    }
    Ok(())
}
