//! The built `bmu` for the suites that run it (`tests/resume.rs`, `tests/prop_checkpoint.rs`). The
//! root package does not depend on `bmu-cli`, so the binary is found next to the test's own
//! executable (`target/<profile>/bmu`) and built with the same cargo and profile first.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

pub fn bmu_binary() -> &'static Path {
    static BINARY: OnceLock<PathBuf> = OnceLock::new();
    BINARY.get_or_init(|| {
        let exe = std::env::current_exe().expect("the test knows its own path");
        // target/<profile>/deps/<test>-<hash>
        let profile_dir =
            exe.parent().and_then(Path::parent).expect("test binary under target/<profile>/deps");
        let binary = profile_dir.join(format!("bmu{}", std::env::consts::EXE_SUFFIX));
        let target_dir = profile_dir.parent().expect("target dir");
        let release = profile_dir.file_name().is_some_and(|n| n == "release");
        // Always ask cargo: it rebuilds only when the sources changed, so the binary is never stale.
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
        let mut build = Command::new(cargo);
        build.args(["build", "-p", "bmu-cli", "--bin", "bmu"]).env("CARGO_TARGET_DIR", target_dir);
        if release {
            build.arg("--release");
        }
        let status = build.status().expect("cargo runs");
        assert!(status.success(), "cannot build bmu");
        assert!(binary.exists(), "no bmu at {}", binary.display());
        binary
    })
}
