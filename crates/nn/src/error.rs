//! The one error type of the engine.

/// Errors from bad input to the engine: settings out of range, tensor files that do not
/// fit a network.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NnError {
    /// A setting is out of range.
    #[error("{setting}: {reason}")]
    InvalidSetting {
        /// The setting's name (a field of the config that holds it).
        setting: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// Serialized tensors are malformed or do not fit the network they are loaded into.
    #[error("{reason}")]
    Tensors {
        /// What is wrong, naming the tensor.
        reason: String,
    },
}

impl NnError {
    /// An [`NnError::InvalidSetting`].
    pub fn setting(setting: impl Into<String>, reason: impl Into<String>) -> Self {
        NnError::InvalidSetting {
            setting: setting.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn tensors(reason: impl Into<String>) -> Self {
        NnError::Tensors {
            reason: reason.into(),
        }
    }
}
