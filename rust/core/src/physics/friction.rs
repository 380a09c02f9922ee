//! The friction reserve, one concept for every part that keeps one: the window NMPC's force
//! constraints, the stance guard's margins, the residual shield's check and the friction reward
//! (docs/MODEL.md §18). A reserve is a relative backoff `b` in `[0, 1)` of the friction coefficient
//! \[1\]: the margins are taken on the cone `(1 - b) mu` instead of `mu`, so that a ground whose
//! friction is lower than the model's by up to a fraction `b` keeps them too. `b = 0` is the
//! model's own cone. Each part has its own value of `b` (they may differ); where two parts' reserves
//! apply at once, [`combined_backoff`] is the one kept.

use crate::error::BipedError;

/// The friction coefficient of the cone a reserve `backoff` keeps, `(1 - b) mu`, for a ground of
/// friction coefficient `friction` \[1\].
pub fn backed_off_friction(backoff: f64, friction: f64) -> f64 {
    (1.0 - backoff) * friction
}

/// The reserve that keeps both `a` and `b`: the larger backoff, whose cone lies inside the other's.
pub fn combined_backoff(a: f64, b: f64) -> f64 {
    a.max(b)
}

/// Refuses a backoff outside `[0, 1)` (NaN included) as an `InvalidParameter` of `name`.
pub fn check_backoff(name: &'static str, backoff: f64) -> Result<(), BipedError> {
    if (0.0..1.0).contains(&backoff) {
        Ok(())
    } else {
        Err(BipedError::InvalidParameter { name, reason: format!("must be in [0, 1), got {backoff}") })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reserve_shrinks_the_cone_and_two_keep_the_larger() {
        assert_eq!(backed_off_friction(0.0, 0.3), 0.3);
        assert!((backed_off_friction(0.2, 0.3) - 0.24).abs() < 1e-15);
        assert_eq!(combined_backoff(0.05, 0.2), 0.2);
        assert_eq!(combined_backoff(0.2, 0.0), 0.2);
        for bad in [1.0, -0.1, f64::NAN, f64::INFINITY] {
            assert!(check_backoff("b", bad).is_err(), "{bad}");
        }
        assert!(check_backoff("b", 0.0).is_ok() && check_backoff("b", 0.99).is_ok());
    }
}
