//! `chad`: parses the command line and runs a subcommand.

mod bench;
mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    quiet_vulkan_device_select();
    quiet_broken_pipe();
    let args = std::env::args_os().enumerate().flat_map(|(i, arg)| match arg.to_str().and_then(bench::old_name) {
        Some(split) if i == 1 => split.map(Into::into).to_vec(),
        _ => vec![arg],
    });
    let parsed = cli::Cli::parse_from(args);
    match cli::run(parsed) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// A reader that stops early (`chad info M | head`) closes the pipe, and the next line printed
/// fails; Rust ignores SIGPIPE, so `println!` panics with "failed printing to stdout: Broken
/// pipe". That is no failure of the command: the process ends quietly with success, as a
/// command-line tool does. Every other panic is reported as before.
fn quiet_broken_pipe() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info.payload_as_str().unwrap_or_default();
        if message.contains("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(0);
        }
        report(info);
    }));
}

/// Mesa's implicit Vulkan layer `VK_LAYER_MESA_device_select` connects to a Wayland display
/// while the adapters are listed, and without a Wayland session libwayland prints
/// "error: XDG_RUNTIME_DIR is invalid or not set" for every listing, an error that is none: the
/// layer only reorders GPUs, which wgpu does itself. Outside a Wayland session it is switched
/// off through its documented `NODEVICE_SELECT=1`, unless the user set that variable. Runs
/// first in `main`, before any other thread exists.
fn quiet_vulkan_device_select() {
    let wayland = std::env::var_os("WAYLAND_DISPLAY").is_some() || std::env::var_os("WAYLAND_SOCKET").is_some();
    if cfg!(target_os = "linux") && !wayland && std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}
