//! `chad model`: work on model files. `chad model rewrite IN OUT` gives a file written before
//! checksums existed (which loads unchecked) a checksum, after checking every tensor.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};

#[derive(Debug, Args)]
pub struct ModelArgs {
    #[command(subcommand)]
    pub command: ModelCommand,
}

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Load a model file (every tensor checked for its shape and for NaN or infinity) and write
    /// it again, atomically, with a checksum: a later damaged copy is then refused on loading.
    Rewrite {
        /// The model file to read.
        input: PathBuf,
        /// Where to write it (may be the same file).
        output: PathBuf,
    },
}

pub fn run(args: &ModelArgs) -> anyhow::Result<()> {
    match &args.command {
        ModelCommand::Rewrite { input, output } => {
            let before = chad::model::protection(input).with_context(|| format!("reading {}", input.display()))?;
            let checked = chad::model::rewrite(input, output).with_context(|| format!("rewriting {}", input.display()))?;
            let after = chad::model::protection(output).with_context(|| format!("reading back {}", output.display()))?;
            let was = match before {
                chad::model::Protection::Checksum(_) => "it had a checksum already",
                chad::model::Protection::Unprotected => "it had no checksum",
            };
            println!("{}: {checked} values checked, all finite; {was}", input.display());
            println!("wrote {} ({})", output.display(), after.advice(output));
            Ok(())
        }
    }
}
