//! Typed errors of the library. The CLI adds file context with `anyhow`.

use thiserror::Error;

/// An MDP, domain or task that cannot be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MdpError {
    /// The discount factor is outside `[0, 1)`.
    #[error("gamma must be in [0, 1), found {}", number(*.0))]
    Gamma(f64),
    /// Array sizes or indices do not fit together.
    #[error("{0}")]
    Shape(String),
    /// A probability row is negative, not finite, or does not sum to 1.
    #[error("{0}")]
    Probability(String),
    /// A reward is not finite, or bounds the values beyond
    /// [`crate::mdp::MAX_VALUE_BOUND`] (the message says which).
    #[error("{0}")]
    Reward(String),
    /// A size beyond one of the limits (see `crate::mdp::MAX_STATE_ACTIONS`
    /// and `crate::gridworld::MAX_CELLS`).
    #[error("{0}")]
    Limit(String),
}

/// A number for an error message: `1e308` rather than 309 digits.
pub(crate) fn number(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-5..1e15).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// Invalid parameters of a solver, learner or transfer method.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("invalid parameter `{name}`: {message}")]
pub struct ParamError {
    /// The parameter's name as the user spells it.
    pub name: &'static str,
    /// What is wrong with it.
    pub message: String,
}

impl ParamError {
    /// The error for parameter `name`.
    pub fn new(name: &'static str, message: impl Into<String>) -> Self {
        Self {
            name,
            message: message.into(),
        }
    }

    /// `name: message`, the one-line form the configuration readers and the
    /// Python package give (`readmit.share: must be in (0, 1], found 0`).
    ///
    /// ```
    /// use action_transfer::error::ParamError;
    ///
    /// assert_eq!(ParamError::new("alpha", "must be positive").keyed(), "alpha: must be positive");
    /// ```
    pub fn keyed(&self) -> String {
        format!("{}: {}", self.name, self.message)
    }
}

/// Checks `lo <= x <= hi` (and that `x` is a number).
pub(crate) fn check_range(name: &'static str, x: f64, lo: f64, hi: f64) -> Result<(), ParamError> {
    if x.is_nan() || x < lo || x > hi {
        return Err(ParamError::new(
            name,
            format!("must be in [{}, {}], found {}", number(lo), number(hi), number(x)),
        ));
    }
    Ok(())
}

/// Checks `x > 0` (and finite).
pub(crate) fn check_positive(name: &'static str, x: f64) -> Result<(), ParamError> {
    if !(x.is_finite() && x > 0.0) {
        return Err(ParamError::new(
            name,
            format!("must be a positive number, found {}", number(x)),
        ));
    }
    Ok(())
}

/// Parameters that passed their `check()`: an algorithm that takes
/// `&Valid<P>` never sees invalid ones (linfa's `ParamGuard`). Configs
/// deserialise into the plain parameter struct and are checked once.
#[derive(Debug, Clone, PartialEq)]
pub struct Valid<P>(pub(crate) P);

impl<P> std::ops::Deref for Valid<P> {
    type Target = P;

    fn deref(&self) -> &P {
        &self.0
    }
}

impl<P> Valid<P> {
    /// The checked parameters.
    pub fn into_inner(self) -> P {
        self.0
    }
}

/// Why a learning run could not be carried out.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RunError {
    /// Invalid parameters.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// Why an environment could not do what was asked.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EnvError {
    /// The environment cannot start from a given observation.
    #[error("this environment cannot start an episode from a given state")]
    NoResetTo,
    /// The given start is not a possible start state.
    #[error("not a possible start state: {0}")]
    BadStart(String),
    /// The environment itself failed (a foreign environment raised).
    #[error("{0}")]
    Failed(String),
}

/// A configuration of the experiment (a TOML file, its `--set` overrides,
/// or the keyword arguments of the Python package) that cannot be used:
/// one line naming the key (`rtp.phi`, `learner.episodes`) and the
/// problem, the same from every front door.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{0}")]
pub struct ConfigError(String);

impl ConfigError {
    /// The error whose whole message is `message`.
    pub fn new(message: impl Into<String>) -> Self {
        Self(message.into())
    }

    /// The same error with `context` before it (`override rtp.phi=2: ...`).
    pub fn context(self, context: impl std::fmt::Display) -> Self {
        Self(format!("{context}: {}", self.0))
    }
}

impl From<ParamError> for ConfigError {
    fn from(e: ParamError) -> Self {
        Self(e.to_string())
    }
}

/// Returns a [`ConfigError`] whose message is the formatted arguments.
macro_rules! bail_config {
    ($($arg:tt)*) => {
        return Err($crate::error::ConfigError::new(format!($($arg)*)))
    };
}
pub(crate) use bail_config;
