//! The IPC domain of one run: an iceoryx2 config whose prefix (separates `/dev/shm` names) and
//! root path (node and service files, event sockets) are derived from the run id, so parallel
//! runs and tests never see each other's samples. Built from `Config::default()`, never from the
//! global config file (ipc-rerun-notes: `global_config()` reads `./config/iceoryx2.toml`).

use crate::transport::{TransportError, transport};
use iceoryx2::config::Config;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use std::path::{Path as StdPath, PathBuf};
use std::time::Duration;

/// The longest run root (`<base>/<run id>`) whose iceoryx2 event socket paths fit in 108
/// bytes: measured with a 24-character run id, a 16-character base works and a 19-character
/// one fails ("create listener … ResourceCreationFailed").
const MAX_RUN_ROOT_LEN: usize = 41;

/// Where the domain of `run_id` lives unless [`IpcDomain::with_root_base`] says otherwise:
/// the user's `$XDG_RUNTIME_DIR/sms/` when that names an absolute directory and the run's
/// root under it is short enough for the socket paths, else `/tmp/sms-<uid>/`. Per user, so
/// that a directory of the same name another user made first can neither hold this user's
/// runs nor block them (it would be refused, see [`IpcDomain::prepare_root`]).
pub fn default_root_base(run_id: &RunId) -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR") {
        let base = PathBuf::from(x).join("sms");
        if base.is_absolute()
            && base.parent().is_some_and(StdPath::is_dir)
            && base.as_os_str().len() + 1 + run_id.as_str().len() <= MAX_RUN_ROOT_LEN
        {
            return base;
        }
    }
    // SAFETY: getuid has no preconditions and cannot fail
    let uid = unsafe { libc::getuid() };
    PathBuf::from(format!("/tmp/sms-{uid}"))
}

/// Longest run id (keeps socket paths short).
pub const MAX_RUN_ID_LEN: usize = 24;
const SHM_DIR: &str = "/dev/shm";

/// A validated run id: 1–24 characters of `[a-z0-9-]`, starting with a letter or digit.
///
/// The prefix is `sms_<id>_`: since `_` cannot occur in an id, no run's prefix is a prefix of
/// another's, so removing one run's files never touches another run.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RunId(String);

impl RunId {
    /// Validates `id`.
    pub fn new(id: &str) -> Result<RunId, TransportError> {
        let err = |reason| TransportError::InvalidRunId {
            id: id.to_string(),
            reason,
        };
        if id.is_empty() || id.len() > MAX_RUN_ID_LEN {
            return Err(err("length must be 1..=24 characters"));
        }
        if !id
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
        {
            return Err(err("allowed characters are a-z, 0-9 and '-'"));
        }
        if id.starts_with('-') {
            return Err(err("must start with a letter or digit"));
        }
        Ok(RunId(id.to_string()))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// `path` as a directory of this user's: created mode 0700 where missing; refused where it is
/// a symbolic link or not a directory, is another user's, or is writable by group or others;
/// the `forbidden` mode bits (e.g. 0o077 for the run root) removed from one of ours.
fn private_dir(path: &StdPath, forbidden: u32) -> Result<(), TransportError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let untrusted = |problem: String| TransportError::UntrustedDirectory {
        path: path.display().to_string(),
        problem,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(source) => {
            return Err(TransportError::Io {
                path: path.display().to_string(),
                source,
            });
        }
    }
    let meta = std::fs::symlink_metadata(path).map_err(|source| TransportError::Io {
        path: path.display().to_string(),
        source,
    })?;
    if !meta.is_dir() {
        return Err(untrusted("not a directory (or a symbolic link)".into()));
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    if meta.uid() != me {
        return Err(untrusted(format!(
            "owned by uid {}, not this user (uid {me})",
            meta.uid()
        )));
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o022 != 0 {
        // others could have put files in it already
        return Err(untrusted(format!(
            "mode {mode:o}: writable by group or others"
        )));
    }
    if mode & forbidden != 0 {
        // ours and unwritable by others, only too open to read: close it
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode & !forbidden))
            .map_err(|source| TransportError::Io {
                path: path.display().to_string(),
                source,
            })?;
    }
    Ok(())
}

/// Outcome of cleaning the stale resources of a run's dead nodes.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct DeadNodeCleanup {
    /// Dead nodes whose stale resources iceoryx2 removed.
    pub cleaned: usize,
    /// Dead nodes iceoryx2 could not clean (e.g. a process killed half-way through creating a
    /// service), with the reason. Their files stay until [`IpcDomain::remove`] deletes them.
    pub failed: Vec<String>,
    /// Process ids of the dead nodes found (where iceoryx2 could tell).
    pub pids: Vec<u32>,
}

/// Counts of a domain teardown.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Removal {
    /// Dead nodes found, and how iceoryx2's cleanup of them went.
    pub dead_nodes: DeadNodeCleanup,
    /// Files removed from `/dev/shm` (whatever iceoryx2 left).
    pub shm_files: usize,
}

/// The iceoryx2 configuration of one run.
#[derive(Debug, Clone)]
pub struct IpcDomain {
    run_id: RunId,
    root: PathBuf,
    config: Config,
}

impl IpcDomain {
    /// The domain of `run_id` under [`default_root_base`].
    pub fn new(run_id: &RunId) -> Result<IpcDomain, TransportError> {
        IpcDomain::with_root_base(run_id, &default_root_base(run_id))
    }

    /// The domain of `run_id` under `root_base` (an absolute directory).
    pub fn with_root_base(
        run_id: &RunId,
        root_base: &StdPath,
    ) -> Result<IpcDomain, TransportError> {
        let root = root_base.join(run_id.as_str());
        let mut root_text = root.to_string_lossy().into_owned();
        root_text.push('/');
        let mut config = Config::default();
        let prefix = format!("sms_{}_", run_id.as_str());
        config.global.prefix =
            FileName::new(prefix.as_bytes()).map_err(transport(|| format!("prefix {prefix:?}")))?;
        config.global.set_root_path(
            &Path::new(root_text.as_bytes())
                .map_err(transport(|| format!("root path {root_text:?}")))?,
        );
        Ok(IpcDomain {
            run_id: run_id.clone(),
            root,
            config,
        })
    }

    /// The run id.
    pub fn run_id(&self) -> &RunId {
        &self.run_id
    }

    /// The iceoryx2 config every node of this run must be created with.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The `/dev/shm` name prefix of this run.
    pub fn prefix(&self) -> String {
        format!("sms_{}_", self.run_id.as_str())
    }

    /// The root directory of this run's node and service files.
    pub fn root_path(&self) -> &StdPath {
        &self.root
    }

    /// Creates a node of this run named `name`, in this user's private run directory
    /// ([`IpcDomain::prepare_root`]), and leaves the run's `/dev/shm` files private
    /// ([`IpcDomain::restrict_shm`]).
    pub fn create_node(&self, name: &str) -> Result<Node<ipc::Service>, TransportError> {
        self.prepare_root()?;
        let node_name = NodeName::new(name).map_err(transport(|| format!("node name {name:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<ipc::Service>()
            .map_err(transport(|| format!("create node {name}")))?;
        self.restrict_shm()?;
        Ok(node)
    }

    /// Makes the run's root directory and its parent (the root base) this user's own: creates
    /// them mode 0700 where missing, and refuses either where it is a symbolic link or not a
    /// directory, belongs to another user, or others may write to it; the run root is closed
    /// to group and others (0700). Why: the root base sits in a world-writable `/tmp` under a
    /// predictable name, and a directory another user created first would hold this run's node
    /// and service files.
    pub fn prepare_root(&self) -> Result<(), TransportError> {
        let base = self.root.parent().unwrap_or(StdPath::new("/"));
        private_dir(base, 0o022)?;
        private_dir(&self.root, 0o077)
    }

    /// Removes group and other access from this run's `/dev/shm` files (iceoryx2 leaves its
    /// `…global_mgmt` segment mode 0666; every process of a run is the same user). Returns how
    /// many it changed.
    pub fn restrict_shm(&self) -> Result<usize, TransportError> {
        use std::os::unix::fs::PermissionsExt;
        let prefix = self.prefix();
        let mut changed = 0;
        for entry in std::fs::read_dir(SHM_DIR).into_iter().flatten().flatten() {
            if !entry.file_name().to_string_lossy().starts_with(&prefix) {
                continue;
            }
            let path = entry.path();
            let Ok(meta) = std::fs::symlink_metadata(&path) else {
                continue; // removed meanwhile
            };
            let mode = meta.permissions().mode();
            if meta.is_file() && mode & 0o077 != 0 {
                std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode & 0o700))
                    .map_err(|source| TransportError::Io {
                        path: path.display().to_string(),
                        source,
                    })?;
                changed += 1;
            }
        }
        Ok(changed)
    }

    /// Counts this run's alive nodes.
    pub fn alive_nodes(&self) -> Result<usize, TransportError> {
        let mut alive = 0;
        Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Alive(_) = state {
                alive += 1;
            }
            CallbackProgression::Continue
        })
        .map_err(transport(|| "list nodes"))?;
        Ok(alive)
    }

    /// Removes the stale resources of this run's dead nodes (a crashed or killed process).
    /// Best effort: a node iceoryx2 cannot clean is reported in the result, not an error, since
    /// a process may die at any instruction.
    pub fn clean_dead_nodes(&self) -> Result<DeadNodeCleanup, TransportError> {
        let mut dead = Vec::new();
        Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                dead.push(view);
            }
            CallbackProgression::Continue
        })
        .map_err(transport(|| "list nodes"))?;
        let mut outcome = DeadNodeCleanup::default();
        for view in dead {
            if let Ok(pid) = view.id().pid::<ipc::Service>() {
                outcome.pids.push(pid.value() as u32);
            }
            let id = format!("{:?}", view.id());
            match view.blocking_remove_stale_resources(Duration::from_millis(500)) {
                Ok(()) => outcome.cleaned += 1,
                Err(e) => outcome.failed.push(format!("node {id}: {e:?}")),
            }
        }
        Ok(outcome)
    }

    /// What this run left behind: its `/dev/shm` files and its root directory, if present.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let prefix = self.prefix();
        let mut found: Vec<PathBuf> = std::fs::read_dir(SHM_DIR)
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .map(|e| e.path())
            .collect();
        if self.root.exists() {
            found.push(self.root.clone());
        }
        found.sort();
        found
    }

    /// Tears the whole domain down: stale resources of dead nodes, then every remaining
    /// `/dev/shm` file of the prefix and the root directory, whether or not iceoryx2 could clean
    /// them. Refuses while any node of the run is alive (removing live shared memory would break
    /// a running pipeline); with none alive, deleting by force is safe.
    pub fn remove(&self) -> Result<Removal, TransportError> {
        let alive = self.alive_nodes()?;
        if alive > 0 {
            return Err(TransportError::DomainInUse {
                run_id: self.run_id.to_string(),
                alive,
            });
        }
        let dead_nodes = self.clean_dead_nodes()?;
        let mut shm_files = 0;
        for path in self.leftovers() {
            let result = if path == self.root {
                std::fs::remove_dir_all(&path)
            } else {
                shm_files += 1;
                std::fs::remove_file(&path)
            };
            match result {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => {
                    return Err(TransportError::Io {
                        path: path.display().to_string(),
                        source,
                    });
                }
            }
        }
        Ok(Removal {
            dead_nodes,
            shm_files,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_validated() {
        for ok in ["a", "run-01", "0123456789abcdefghijklmn"] {
            assert!(RunId::new(ok).is_ok(), "{ok}");
        }
        for bad in [
            "",
            "Run",
            "a_b",
            "-a",
            "a/b",
            "0123456789abcdefghijklmno",
            "a.b",
        ] {
            assert!(RunId::new(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn no_prefix_is_a_prefix_of_another() {
        let ids = ["ab", "abc", "ab-c", "a", "b-ab"];
        for a in ids {
            for b in ids {
                let (pa, pb) = (
                    IpcDomain::new(&RunId::new(a).unwrap()).unwrap().prefix(),
                    IpcDomain::new(&RunId::new(b).unwrap()).unwrap().prefix(),
                );
                assert_eq!(pb.starts_with(&pa), a == b, "{pa} vs {pb}");
            }
        }
    }

    #[test]
    fn config_carries_prefix_and_root() {
        let d = IpcDomain::new(&RunId::new("unit-cfg").unwrap()).unwrap();
        assert_eq!(d.config().global.prefix.to_string(), "sms_unit-cfg_");
        let base = default_root_base(&RunId::new("unit-cfg").unwrap());
        assert_eq!(
            d.config().global.root_path().to_string(),
            format!("{}/unit-cfg/", base.display())
        );
        // per user: the uid's own directory unless the runtime directory is the user's
        let uid = unsafe { libc::getuid() };
        assert!(
            base == StdPath::new(&format!("/tmp/sms-{uid}"))
                || base.starts_with(std::env::var("XDG_RUNTIME_DIR").unwrap()),
            "{base:?}"
        );
    }

    #[test]
    fn node_lifecycle_leaves_nothing_after_remove() {
        let d = IpcDomain::new(&RunId::new("unit-node").unwrap()).unwrap();
        d.remove().unwrap();
        {
            let node = d.create_node("unit").unwrap();
            assert_eq!(d.alive_nodes().unwrap(), 1);
            assert!(matches!(
                d.remove(),
                Err(TransportError::DomainInUse { alive: 1, .. })
            ));
            drop(node);
        }
        d.remove().unwrap();
        assert_eq!(d.leftovers(), Vec::<PathBuf>::new());
    }

    /// Setup: a node of a fresh run. Expected: the run's root is mode 0700 and every one of its
    /// `/dev/shm` files is closed to group and others (iceoryx2 creates its `…global_mgmt`
    /// segment 0666: `restrict_shm` must have changed at least that one, so the check can fail).
    #[test]
    fn a_run_s_directory_and_shared_memory_are_private() {
        use std::os::unix::fs::PermissionsExt;
        let d = IpcDomain::new(&RunId::new("unit-private").unwrap()).unwrap();
        d.remove().unwrap();
        let node = d.create_node("unit").unwrap();
        let mode = |p: &StdPath| std::fs::metadata(p).unwrap().permissions().mode() & 0o7777;
        assert_eq!(mode(d.root_path()), 0o700);
        let shm: Vec<PathBuf> = d
            .leftovers()
            .into_iter()
            .filter(|p| p.starts_with(SHM_DIR))
            .collect();
        assert!(
            shm.iter()
                .any(|p| p.to_string_lossy().ends_with("global_mgmt")),
            "{shm:?}"
        );
        for p in &shm {
            assert_eq!(mode(p) & 0o077, 0, "{} is {:o}", p.display(), mode(p));
        }
        drop(node);
        d.remove().unwrap();
        assert_eq!(d.leftovers(), Vec::<PathBuf>::new());
    }

    /// Setup: run roots under a private test base: one writable by others, one a symbolic
    /// link, one readable by others, and (as root) one owned by another user. Expected: the
    /// first, second and fourth are refused naming the path, the third is closed to 0700.
    #[test]
    fn a_run_directory_another_user_could_have_made_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let base = std::env::temp_dir().join(format!("smsnav-unit-roots-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o700)).unwrap();
        let domain = |id: &str| IpcDomain::with_root_base(&RunId::new(id).unwrap(), &base).unwrap();
        let open = domain("open");
        std::fs::create_dir(open.root_path()).unwrap();
        std::fs::set_permissions(open.root_path(), std::fs::Permissions::from_mode(0o777)).unwrap();
        let link = domain("link");
        std::os::unix::fs::symlink(&base, link.root_path()).unwrap();
        let readable = domain("readable");
        std::fs::create_dir(readable.root_path()).unwrap();
        std::fs::set_permissions(readable.root_path(), std::fs::Permissions::from_mode(0o755))
            .unwrap();
        for d in [&open, &link] {
            match d.prepare_root() {
                Err(TransportError::UntrustedDirectory { path, .. }) => {
                    assert_eq!(path, d.root_path().display().to_string())
                }
                other => panic!("{}: {other:?}", d.root_path().display()),
            }
        }
        readable.prepare_root().unwrap();
        let mode = std::fs::metadata(readable.root_path())
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o7777, 0o700);
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } == 0 {
            let theirs = domain("theirs");
            std::fs::create_dir(theirs.root_path()).unwrap();
            std::fs::set_permissions(theirs.root_path(), std::fs::Permissions::from_mode(0o700))
                .unwrap();
            std::os::unix::fs::chown(theirs.root_path(), Some(65534), Some(65534)).unwrap();
            let e = theirs.prepare_root().unwrap_err();
            assert!(e.to_string().contains("owned by uid 65534"), "{e}");
        }
        std::fs::remove_dir_all(&base).unwrap();
    }
}
