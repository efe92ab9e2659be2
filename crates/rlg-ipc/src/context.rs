//! Which iceoryx2 instance a process talks to: an [`IpcContext`] holds the
//! iceoryx2 config (root path, `global.prefix`) that every rlgd process and
//! `rlg-client` use, built once at a binary's edge from a [`Discovery`]
//! (what that binary read from its environment or flags). This crate never
//! reads the environment itself.

use std::path::{Path, PathBuf};

use iceoryx2::config::{Config, ConfigCreationError};
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::{
    ipc, CallbackProgression, FileName, FilePath, Node, NodeBuilder, NodeName, SemanticString,
    SemanticStringError, SignalHandlingMode,
};

use crate::access::{check_access, AccessDenied};

/// The iceoryx2 config file of an installed rlgd (`deploy/install.sh`):
/// its own root path (`/run/rlgd/iceoryx2/`) and prefix, so that rlgd
/// neither shares `/tmp/iceoryx2/` with other users' iceoryx2 programs nor
/// changes their configuration.
pub const INSTALLED_CONFIG: &str = "/etc/rlgd/iceoryx2.toml";

/// Environment variable naming the iceoryx2 config file (overrides
/// [`INSTALLED_CONFIG`]); read by the binaries into [`Discovery::config_file`].
pub const CONFIG_ENV: &str = "RLGD_IOX2_CONFIG";

/// Environment variable setting iceoryx2's `global.prefix` (isolated
/// instances, tests); read by the binaries into [`Discovery::prefix`].
pub const PREFIX_ENV: &str = "RLGD_IOX2_PREFIX";

/// What a binary found out about the iceoryx2 instance to use (from
/// [`CONFIG_ENV`], [`PREFIX_ENV`], `HOME`, or its flags); all `None`: an
/// installed rlgd's config or iceoryx2's defaults.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Discovery {
    /// The iceoryx2 config file (else [`INSTALLED_CONFIG`] if it exists,
    /// else iceoryx2's own lookup).
    pub config_file: Option<PathBuf>,
    /// iceoryx2 `global.prefix` (else the config's).
    pub prefix: Option<String>,
    /// The home directory, for iceoryx2's `~/.config/iceoryx2/iceoryx2.toml`.
    pub home: Option<PathBuf>,
}

impl Discovery {
    /// From variables looked up by `var` (a binary passes
    /// `std::env::var_os`; this crate reads no environment itself):
    /// [`CONFIG_ENV`], [`PREFIX_ENV`] (ignored unless UTF-8) and `HOME`.
    pub fn from_vars(var: impl Fn(&str) -> Option<std::ffi::OsString>) -> Self {
        Self {
            config_file: var(CONFIG_ENV).map(PathBuf::from),
            prefix: var(PREFIX_ENV).and_then(|s| s.into_string().ok()),
            home: var("HOME").map(PathBuf::from),
        }
    }

    /// Just a prefix: an isolated instance with the installed or default config.
    pub fn with_prefix(prefix: &str) -> Self {
        Self {
            prefix: Some(prefix.to_string()),
            ..Self::default()
        }
    }
}

/// Why an [`IpcContext`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    /// The config file's name is not an iceoryx2 file path.
    #[error("iceoryx2 config {}: not a valid path", file.display())]
    ConfigPath {
        /// The file.
        file: PathBuf,
        /// iceoryx2's error.
        #[source]
        source: SemanticStringError,
    },
    /// The config file could not be read or parsed.
    #[error("iceoryx2 config {}", file.display())]
    ConfigFile {
        /// The file.
        file: PathBuf,
        /// iceoryx2's error.
        #[source]
        source: ConfigCreationError,
    },
    /// The prefix is not an iceoryx2 prefix (a file name: no `/`, not empty,
    /// at most 255 bytes).
    #[error("`{prefix}` is not a valid iceoryx2 prefix (a file name)")]
    Prefix {
        /// The prefix.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: SemanticStringError,
    },
}

/// Why a node could not be created.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The name is not an iceoryx2 node name.
    #[error("`{name}` is not a valid iceoryx2 node name")]
    Name {
        /// The node name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: SemanticStringError,
    },
    /// This process may not use the iceoryx2 files of the running rlgd.
    #[error(transparent)]
    Access(#[from] AccessDenied),
    /// iceoryx2 refused.
    #[error("creating iceoryx2 node `{name}`")]
    Create {
        /// The node name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: NodeCreationFailure,
    },
}

/// The iceoryx2 instance of one rlgd (config with root path and prefix);
/// makes the nodes, after [`check_access`].
///
/// Invariant: every process of one rlgd (its stages, monitors, clients)
/// builds its context from the same [`Discovery`] inputs, or they do not
/// see each other's services.
#[derive(Debug, Clone)]
pub struct IpcContext {
    config: Config,
}

impl IpcContext {
    /// The config of `d`: the file `d.config_file`, else [`INSTALLED_CONFIG`]
    /// if it exists, else iceoryx2's own lookup (`./config/iceoryx2.toml`,
    /// `$HOME/.config/iceoryx2/iceoryx2.toml`, `/etc/iceoryx2/iceoryx2.toml`)
    /// or its defaults; then `global.prefix` from `d.prefix` if set.
    pub fn discover(d: &Discovery) -> Result<Self, ContextError> {
        let file = d
            .config_file
            .clone()
            .or_else(|| Some(PathBuf::from(INSTALLED_CONFIG)).filter(|p| p.exists()));
        let mut config = match file {
            Some(file) => {
                let path =
                    FilePath::new(file.as_os_str().as_encoded_bytes()).map_err(|source| {
                        ContextError::ConfigPath {
                            file: file.clone(),
                            source,
                        }
                    })?;
                Config::from_file(&path)
                    .map_err(|source| ContextError::ConfigFile { file, source })?
            }
            None => {
                // iceoryx2 warns in every process when none of its files
                // exists; the defaults are what rlgd wants then, without
                // the warning
                let mut candidates = vec![
                    PathBuf::from("config/iceoryx2.toml"),
                    PathBuf::from("/etc/iceoryx2/iceoryx2.toml"),
                ];
                if let Some(home) = &d.home {
                    candidates.push(home.join(".config/iceoryx2/iceoryx2.toml"));
                }
                if candidates.iter().any(|p| Path::new(p).exists()) {
                    Config::global_config().clone()
                } else {
                    Config::default()
                }
            }
        };
        if let Some(p) = &d.prefix {
            config.global.prefix =
                FileName::new(p.as_bytes()).map_err(|source| ContextError::Prefix {
                    prefix: p.clone(),
                    source,
                })?;
        }
        Ok(Self { config })
    }

    /// [`IpcContext::discover`] with just a prefix (tests, a second instance).
    pub fn with_prefix(prefix: &str) -> Result<Self, ContextError> {
        Self::discover(&Discovery::with_prefix(prefix))
    }

    /// The iceoryx2 config (for `Node::list` and the like).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The iceoryx2 `global.prefix`.
    pub fn prefix(&self) -> String {
        self.config.global.prefix.to_string()
    }

    /// [`check_access`] on this instance's root path.
    pub fn check_access(&self) -> Result<(), AccessDenied> {
        check_access(&self.config)
    }

    /// The names of the nodes alive in this instance now, in iceoryx2's
    /// listing order; a node whose details cannot be read is left out, and
    /// a listing that fails part way gives what it read.
    ///
    /// Compiled here once (iceoryx2's listing reads each node's details
    /// with its TOML deserializer: generic code that every crate calling
    /// `Node::list` would compile again).
    #[inline(never)]
    pub fn alive_node_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        let _ = Node::<ipc::Service>::list(&self.config, |s| {
            if let NodeState::Alive(v) = s {
                if let Some(d) = v.details() {
                    names.push(d.name().as_str().to_owned());
                }
            }
            CallbackProgression::Continue
        });
        names
    }

    /// A node named `name`; signals are left to the caller.
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, NodeError> {
        self.node_with(name, SignalHandlingMode::Disabled)
    }

    /// A node named `name` with iceoryx2's signal handling `mode`, after
    /// [`check_access`] (owner-only files: say so instead of iceoryx2's
    /// internal error).
    pub fn node_with(
        &self,
        name: &str,
        mode: SignalHandlingMode,
    ) -> Result<Node<ipc::Service>, NodeError> {
        let node_name = NodeName::new(name).map_err(|source| NodeError::Name {
            name: name.to_string(),
            source,
        })?;
        self.check_access()?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .signal_handling_mode(mode)
            .create::<ipc::Service>()
            .map_err(|source| NodeError::Create {
                name: name.to_string(),
                source,
            })
    }
}
