//! Property: whatever the policy outputs and whatever speed limit Nav2 sends, the command never exceeds
//! `v_max` (nor the limit), and garbage in is an error, not a NaN command.

use msg_bridge::command::{next_velocity, twist, SpeedLimit};
use msg_bridge::ObservationContract;
use proptest::prelude::*;

fn limit() -> impl Strategy<Value = SpeedLimit> {
    prop_oneof![
        Just(SpeedLimit::None),
        any::<f32>().prop_map(SpeedLimit::Percentage),
        any::<f32>().prop_map(SpeedLimit::Absolute),
        (0.0f32..150.0).prop_map(SpeedLimit::Percentage),
        (0.0f32..1.0).prop_map(SpeedLimit::Absolute),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn command_never_exceeds_vmax(
        ax in any::<f32>(), ay in any::<f32>(),
        vx in -1.0f32..1.0, vy in -1.0f32..1.0,
        big in any::<bool>(),
        lim in limit(),
    ) {
        let c = ObservationContract::default();
        // Sometimes feed a huge previous velocity too (a bad odometry reading, a previous bug).
        let v_prev = if big { [vx * 1e30, vy * 1e30] } else { [vx, vy] };
        match next_velocity(&c, v_prev, [ax, ay], lim) {
            Ok(v) => {
                prop_assert!(ax.is_finite() && ay.is_finite());
                let n = v[0].hypot(v[1]);
                prop_assert!(n.is_finite());
                prop_assert!(n <= c.v_max * (1.0 + 1e-6), "|v| = {n}");
                let bound = lim.effective(c.v_max);
                if bound.is_finite() {
                    prop_assert!(n <= bound * (1.0 + 1e-6) + 1e-7, "|v| = {n} > limit {bound}");
                }
                let t = twist(v);
                prop_assert_eq!(t.angular.z, 0.0);
            }
            Err(_) => prop_assert!(!(ax.is_finite() && ay.is_finite())),
        }
    }
}
