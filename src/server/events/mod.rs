//! Stream messages: what they say ([`message`]: frame results, track lifecycle, source and drop
//! reports), how tracker outputs become them ([`convert`]), and the per-stream log that numbers,
//! keeps and broadcasts them ([`log`]).

pub mod convert;
pub mod log;
pub mod message;

pub use convert::{At, Converted, EventState};
pub use log::{EventLog, Message, Subscription};
pub use message::{Event, Notice};
