//! Prints the impact of the default gait's nominal orbit (the figures quoted in docs/MODEL.md).
use thruster_biped_core::physics::impact::{relabel, swing_foot_impact};
use thruster_biped_core::physics::kinematics::{foot_velocity, Foot};
use thruster_biped_core::Biped;

fn main() {
    let sys = Biped::default();
    let orbit = sys.orbit();
    println!(
        "nominal orbit q1': theta=0 {:.4}, 0.5 {:.4}, 1 {:.4} rad/s; SS period {:.4} s",
        orbit.stance_velocity(0.0),
        orbit.stance_velocity(0.5),
        orbit.stance_velocity(1.0),
        orbit.step_period
    );
    let pre = sys.state_on_manifold(1.0, orbit.stance_velocity(1.0));
    let impact = swing_foot_impact(sys.model(), &pre.qe, &pre.qde).unwrap();
    println!("impact kind {:?}; rejected two-point pull at the rear foot {:?} N s", impact.kind, impact.rejected_pull);
    println!(
        "landing impulse T {:.4} N {:.4} N s; in cone {}",
        impact.landing_impulse.tangential, impact.landing_impulse.normal, impact.in_friction_cone
    );
    let post_q = relabel(&pre.qe);
    let post_qd = relabel(&impact.qde_post);
    let rear = foot_velocity(sys.model(), &post_q, &post_qd, Foot::Swing);
    println!("post-impact q1' {:.4} rad/s (pre {:.4}); rear-foot velocity ({:.4}, {:.4}) m/s", post_qd[0], pre.qde[0], rear[0], rear[1]);
}
