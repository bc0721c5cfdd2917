//! GR-1's state encoder: the arm part through a Linear, the gripper as a one-hot through
//! another, both joined by a third; and the optional scene-state token.

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

#[derive(Module, Debug)]
pub struct StateEncoder {
    arm: Linear,
    gripper: Linear,
    join: Linear,
}

impl StateEncoder {
    pub fn new(arm_dim: usize, hidden: usize, device: &Device) -> Self {
        Self {
            arm: LinearConfig::new(arm_dim, hidden).init(device),
            gripper: LinearConfig::new(2, hidden).init(device),
            join: LinearConfig::new(2 * hidden, hidden).init(device),
        }
    }

    /// `arm`: [b, t, arm_dim] (normalised); `gripper_open`: [b, t] in {0, 1} → [b, t, hidden].
    pub fn forward(&self, arm: Tensor<3>, gripper_open: Tensor<2, Int>) -> Tensor<3> {
        let one_hot = gripper_open.one_hot::<3>(2).float(); // [b, t, 2]
        let joined = Tensor::cat(
            vec![self.arm.forward(arm), self.gripper.forward(one_hot)],
            2,
        );
        self.join.forward(joined)
    }
}
