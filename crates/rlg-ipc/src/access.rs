//! Who may use rlgd's iceoryx2 files: iceoryx2 0.10 creates every file
//! under its root path and every shared-memory segment owner-only (0600,
//! static configs 0400), so only their owner (or root) can open a service
//! someone else created. [`check_access`] says so before iceoryx2 fails with
//! an opaque internal error.

use std::os::unix::fs::MetadataExt;
use std::path::Path;

use nix::unistd::{geteuid, Uid, User};

/// Why this process may not use rlgd's iceoryx2 files (see [`check_access`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "permission denied on rlgd's iceoryx2 files in {root}: they belong to {owner} and iceoryx2 0.10 \
     creates them owner-only, but this process runs as {user}; run it as {owner} (systemd: \
     User={owner_name}; members of the subscriber group: runuser -u {owner_name} -- COMMAND), \
     or give a separate instance its own root-path (RLGD_IOX2_CONFIG); see deploy/README.md"
)]
pub struct AccessDenied {
    /// The iceoryx2 root path.
    pub root: String,
    /// Its owner, `name (uid N)`.
    pub owner: String,
    /// Its owner's name (or uid).
    pub owner_name: String,
    /// This process's effective user, `name (uid N)`.
    pub user: String,
}

/// The name of user `uid` from the system's user database (`getpwuid_r`:
/// `/etc/passwd` and whatever NSS adds), the uid when not found.
pub fn user_name(uid: u32) -> String {
    match User::from_uid(Uid::from_raw(uid)) {
        Ok(Some(u)) => u.name,
        // not found, or the database could not be read: the number still names them
        Ok(None) | Err(_) => uid.to_string(),
    }
}

/// Checks before touching iceoryx2 that this process can use the files
/// under `config`'s root path. Ok when the root path does not exist yet
/// (this process will create it) or belongs to the effective user (or the
/// effective user is root).
pub fn check_access(config: &iceoryx2::config::Config) -> Result<(), AccessDenied> {
    let root = config.global.root_path().to_string();
    let euid = geteuid().as_raw();
    let who = |uid: u32| format!("`{}` (uid {uid})", user_name(uid));
    match std::fs::metadata(&root) {
        Ok(m) if m.uid() == euid || euid == 0 => Ok(()),
        Ok(m) => Err(AccessDenied {
            root,
            owner: who(m.uid()),
            owner_name: user_name(m.uid()),
            user: who(euid),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
            // not even visible: name the owner of the nearest visible parent
            let owner = Path::new(&root)
                .ancestors()
                .skip(1)
                .find_map(|p| std::fs::metadata(p).ok().filter(|m| m.uid() != 0))
                .map(|m| m.uid());
            Err(AccessDenied {
                root,
                owner: owner
                    .map(who)
                    .unwrap_or_else(|| "rlgd's service account".into()),
                owner_name: owner.map(user_name).unwrap_or_else(|| "rlgd".into()),
                user: who(euid),
            })
        }
        Err(_) => Ok(()),
    }
}
