//! funnelrt controller: funnel law, feedforward and the controller process.
#![deny(missing_docs)]
