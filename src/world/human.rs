//! The scripted human: the spring-damper of eq. (3) at the human grasp point,
//! f_h = K_h (p_h,d − p_h) − D_h ṗ_h with diagonal, scheduled K_h and D_h.

use crate::math::Vec3;
use crate::scene::Human;

#[derive(Clone, Debug)]
pub struct HumanModel {
    pub spec: Human,
}

impl HumanModel {
    /// Human force [N], world, at time `t` [s] for hand position `p` [m] and velocity `v` [m/s].
    pub fn force(&self, t: f64, p: &Vec3, v: &Vec3) -> Vec3 {
        if !self.spec.enabled {
            return Vec3::zeros();
        }
        let k = Vec3::from(self.spec.stiffness.at(t));
        let d = Vec3::from(self.spec.damping.at(t));
        let pd = Vec3::from(self.spec.desired_position_m);
        k.component_mul(&(pd - p)) - d.component_mul(v)
    }

    /// True parameters π_h = [d_h; k_h; K_h p_h,d] of eq. (5) at time `t` (for plots and tests).
    pub fn parameters(&self, t: f64) -> [f64; 9] {
        let k = self.spec.stiffness.at(t);
        let d = self.spec.damping.at(t);
        let pd = self.spec.desired_position_m;
        [
            d[0],
            d[1],
            d[2],
            k[0],
            k[1],
            k[2],
            k[0] * pd[0],
            k[1] * pd[1],
            k[2] * pd[2],
        ]
    }
}
