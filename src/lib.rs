#![doc = include_str!("../docs/architecture.md")]

pub mod editor;
pub mod fs;
pub mod gpu;
pub mod hash;
pub mod image_buf;
pub mod inbetween;
pub mod keys;
pub mod model;
pub mod path;
pub mod pixels;
pub mod pose;
pub mod project;
pub mod rng;
pub mod simd;
pub mod synth;
pub mod video;
pub mod worker;

/// candle allocates a fresh buffer for every tensor op; glibc's malloc returns large ones to
/// the kernel and page-faults them back in, which took a large share of every training step.
/// mimalloc keeps them.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[cfg(test)]
mod tests {
    /// The layers are written once, in `docs/architecture.md` (this crate's doc), and the
    /// README's "Architecture" section is that text, so that the two cannot drift apart; and the
    /// list names every module of the crate.
    #[test]
    fn the_readme_and_the_crate_doc_list_the_same_layers() {
        let arch = include_str!("../docs/architecture.md");
        let readme = include_str!("../README.md");
        let list = &arch[arch.find("One layer per module").expect("the list")..];
        assert!(readme.contains(list), "README.md's Architecture section is not docs/architecture.md's list");
        let lib = include_str!("lib.rs");
        for module in lib.lines().filter_map(|l| l.strip_prefix("pub mod ")).map(|m| m.trim_end_matches(';')) {
            assert!(list.contains(&format!("- `{module}` —")), "docs/architecture.md leaves out `{module}`");
        }
    }
}
