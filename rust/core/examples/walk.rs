//! Walks the default gait and prints one line per gait step.
//!
//! `cargo run --release --example walk -- [steps] [law]` with law `recovery` (default), `zero` or a
//! constant thrust in newtons.

use thruster_biped_core::{simulate, Biped, ConstantThrust, ThrustLaw, VelocityRecoveryThrust, ZeroThrust};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps: u32 = args.get(1).map_or(10, |s| s.parse().expect("steps"));
    let sys = Biped::default();
    let mut law: Box<dyn ThrustLaw> = match args.get(2).map(String::as_str) {
        None | Some("recovery") => Box::new(VelocityRecoveryThrust::default()),
        Some("zero") => Box::new(ZeroThrust),
        Some(v) => Box::new(ConstantThrust(vec![v.parse().expect("thrust [N]")])),
    };
    let orbit = sys.orbit();
    println!(
        "nominal orbit: q1' at theta=0/0.5/1: {:.3} {:.3} {:.3} rad/s, period {:.3} s",
        orbit.stance_velocity(0.0),
        orbit.stance_velocity(0.5),
        orbit.stance_velocity(1.0),
        orbit.step_period
    );
    let start = sys.nominal_start();
    println!("nominal start: q = {:?}, qd = {:?}, rear contact {:?}", start.q().as_slice(), start.qd().as_slice(), start.rear_anchor);
    let result = simulate(&sys, &start, steps, law.as_mut(), false).expect("simulation");
    println!("step  t[s]   peakT[N]  impulse  minN[N]  maxN    ratio   margin  rearLO rearTD  ss[s]  len[m]  q1d_end  impact");
    for s in &result.steps {
        let w = &s.window;
        let (dur, len, q1d, kind) = s.single_support.as_ref().map_or((0.0, 0.0, 0.0, String::from("-")), |ss| {
            (ss.duration, ss.step_length, ss.state.qde[0], ss.impact.map_or("-".into(), |i| format!("{:?}", i.kind)))
        });
        println!(
            "{:4} {:6.3} {:9.3} {:8.4} {:8.3} {:7.3} {:7.4} {:7.3} {:6} {:6} {:6.3} {:7.4} {:8.4}  {}",
            s.index,
            s.start_time,
            w.peak_thrust,
            w.thrust_impulse,
            w.min_stance_normal,
            w.max_stance_normal,
            w.max_friction_ratio,
            w.min_friction_margin,
            w.rear_liftoff,
            w.rear_touchdown,
            dur,
            len,
            q1d,
            kind
        );
    }
    println!("completed {} steps, termination {:?}", result.completed_steps(), result.termination);
}
