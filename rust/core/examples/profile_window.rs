//! Runs DS windows and single-support phases in a loop for profiling:
//! `cargo build --profile profiling --example profile_window && perf record target/profiling/examples/profile_window [window|ss] [repeats]`
//! (or `valgrind --tool=cachegrind` with a few hundred repeats: instruction counts do not depend on the machine's load).
use thruster_biped_core::{ds_interval, single_support, Biped, DsAction, HipTorque, Phase};
fn main() {
    let ss_only = std::env::args().nth(1).as_deref() == Some("ss");
    let sys = Biped::default();
    let mut end = sys.nominal_start();
    while let Phase::Window { .. } = end.phase {
        end = ds_interval(&sys, &end, &DsAction { thrust: &[27.0], hip_torque: HipTorque::Builtin }, None).unwrap().state;
    }
    let mut n = 0.0;
    let repeats: usize = std::env::args().nth(2).map_or(10000, |v| v.parse().expect("repeats: a count"));
    for _ in 0..repeats {
        if ss_only {
            n += single_support(&sys, &end, None).unwrap().state.qde[0];
        } else {
            let mut s = sys.nominal_start();
            while let Phase::Window { .. } = s.phase {
                s = ds_interval(&sys, &s, &DsAction { thrust: &[27.0], hip_torque: HipTorque::Builtin }, None).unwrap().state;
            }
            n += s.qde[0];
        }
    }
    println!("{n}");
}
