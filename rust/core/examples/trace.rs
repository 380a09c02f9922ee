use thruster_biped_core::*;
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let design = GaitDesign { step_half_angle: a[0], torso_lean: a[1], swing_clearance: a[2], degree: 6, nominal_stance_velocity: a[3] };
    let mut model = BipedModel::default();
    model.thrusters[0].max_thrust = 100.0;
    let sys = Biped::new(model, design.design().unwrap(), ControlParams::default(), SimSettings::default()).unwrap();
    let mut l = VelocityRecoveryThrust::default();
    let r = simulate(&sys, &sys.nominal_start(), a[4] as u32, &mut l, true).unwrap();
    let t = r.trajectory.unwrap();
    for e in &t.events { println!("{:.4} step {} {:?}", e.time, e.gait_step, e.kind); }
    let n = t.samples.len();
    for s in t.samples.iter().skip(n.saturating_sub(a[5] as usize)).step_by(a[6] as usize) {
        println!("{:.4} {:?} q={:.3?} qd={:.3?} u={:.3?} F={:?} th={:.2?}", s.time, s.phase, &s.qe.as_slice()[..3], &s.qde.as_slice()[..3], s.torque.as_slice(), s.forces, s.thrust_force.as_slice());
    }
}
