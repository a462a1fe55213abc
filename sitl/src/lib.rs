//! Plumb's software-in-the-loop simulator: the quadrotor + slung-payload plant, sensors, the
//! lockstep runner around the flight core, the paper's scenarios, metrics, logs and plots.

pub mod battery;
pub mod board;
pub mod flightlog;
pub mod ground;
pub mod keystore;
pub mod log;
pub mod metrics;
pub mod mission_file;
pub mod pacer;
pub mod paper;
pub mod plant;
pub mod plot;
pub mod report;
pub mod runner;
pub mod scenario;
pub mod sensors;
pub mod serve;
pub mod sweep;
pub mod udp;
pub mod wind;
