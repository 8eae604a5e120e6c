//! The messages of tensorflow's `event.proto` and `summary.proto` that an
//! event file of scalars uses, with their field numbers (the other fields
//! and `oneof` cases are left out: a decoder skips what it does not know).

/// `tensorflow.Event`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Event {
    /// Seconds since the Unix epoch.
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    /// Global step (here: agent steps).
    #[prost(int64, tag = "2")]
    pub step: i64,
    /// The `what` oneof: `file_version` = 3, `summary` = 5,
    /// `session_log` = 7.
    #[prost(oneof = "event::What", tags = "3, 5, 7")]
    pub what: Option<event::What>,
}

/// The oneof of [`Event`].
pub mod event {
    /// `Event.what`.
    #[derive(Clone, PartialEq, prost::Oneof)]
    pub enum What {
        /// `file_version` (3): `"brain.Event:2"`.
        #[prost(string, tag = "3")]
        FileVersion(String),
        /// `summary` (5).
        #[prost(message, tag = "5")]
        Summary(super::Summary),
        /// `session_log` (7; 6 is the deprecated `log_message`).
        #[prost(message, tag = "7")]
        SessionLog(super::SessionLog),
    }
}

/// `tensorflow.Summary`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Summary {
    /// `value` (1).
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<summary::Value>,
}

/// The nested messages of [`Summary`].
pub mod summary {
    /// `tensorflow.Summary.Value`.
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Value {
        /// `tag` (1).
        #[prost(string, tag = "1")]
        pub tag: String,
        /// The `value` oneof, of which only `simple_value` (2) is used.
        #[prost(oneof = "value::Value", tags = "2")]
        pub value: Option<value::Value>,
    }

    /// The oneof of [`Value`].
    pub mod value {
        /// `Summary.Value.value`.
        #[derive(Clone, PartialEq, prost::Oneof)]
        pub enum Value {
            /// `simple_value` (2): a float scalar.
            #[prost(float, tag = "2")]
            SimpleValue(f32),
        }
    }
}

/// `tensorflow.SessionLog`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct SessionLog {
    /// `status` (1), a [`SessionStatus`].
    #[prost(enumeration = "SessionStatus", tag = "1")]
    pub status: i32,
    /// `checkpoint_path` (2).
    #[prost(string, tag = "2")]
    pub checkpoint_path: String,
    /// `msg` (3).
    #[prost(string, tag = "3")]
    pub msg: String,
}

/// `tensorflow.SessionLog.SessionStatus`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum SessionStatus {
    /// 0.
    StatusUnspecified = 0,
    /// 1: a session (re)started; readers drop earlier events at and
    /// after its step.
    Start = 1,
    /// 2.
    Stop = 2,
    /// 3.
    Checkpoint = 3,
}
