//! The real `hiermap` binary at its edges: numeric flags out of range are refused (exit 2,
//! clap's message naming the flag and its range) instead of panicking, and a pipe closed
//! early ends the process as a Unix filter ends (SIGPIPE), never with a panic.

use std::io::Read;
use std::process::{Command, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hiermap"))
}

fn refused(args: &[&str], flag: &str) {
    let o = bin().args(args).stdin(Stdio::null()).output().expect("the binary runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(flag) && err.contains("is not in"), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

/// The benchmark programs read their flags with clap too.
#[test]
fn benchmark_flags_out_of_range_are_refused() {
    use clap::Parser;
    let max = u64::MAX.to_string();
    let refusal = |parsed: Result<(), clap::Error>, flag: &str| {
        let e = parsed.expect_err("refused").to_string();
        assert!(e.contains(flag) && e.contains("is not in"), "{e}");
    };
    let experience =
        crate::bench_experience::ExperienceBenchArgs::try_parse_from(["experience", "--time-limit-ms", &max]);
    refusal(experience.map(drop), "--time-limit-ms");
    let http = crate::bench_http::HttpBenchArgs::try_parse_from(["http", "--duration-s", &max]);
    refusal(http.map(drop), "--duration-s");
}

#[test]
fn numeric_flags_out_of_range_are_input_errors() {
    let max = u64::MAX.to_string();
    refused(&["generate", "blocks", "--blocks", &max], "--blocks");
    refused(&["generate", "blocks", "--blocks", "0"], "--blocks");
    refused(
        &["plan", "d.pddl", "p.pddl", "--time-limit-ms", &max],
        "--time-limit-ms",
    );
    refused(&["plan", "d.pddl", "p.pddl", "--node-limit", "0"], "--node-limit");
    refused(
        &["experience", "prune", "--older-than-days", "4000000000"],
        "--older-than-days",
    );
    // The largest value allowed works.
    let o = bin()
        .args(["generate", "blocks", "--blocks", "100000", "--seed", "3"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("b100000"));
}

#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    // Several MB of output into a reader that takes 16 bytes and hangs up.
    let mut child = bin()
        .args(["generate", "blocks", "--blocks", "100000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut head = [0u8; 16];
    out.read_exact(&mut head).unwrap();
    drop(out);
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    let status = child.wait().unwrap();
    assert!(
        status.signal() == Some(libc::SIGPIPE) || status.code() == Some(0),
        "{status:?}: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.is_empty(), "nothing on stderr: {err}");
}
