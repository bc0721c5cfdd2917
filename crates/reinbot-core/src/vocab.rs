//! Closed sets of choices, each defined once: the name a config file, a checkpoint and the
//! command line use, the full list (for error messages and `--help`), parsing that refuses an
//! unknown name by listing the valid ones, serde and (with the `clap` feature) `ValueEnum`.

#![allow(clippy::derivable_impls)] // The enums come from `vocabulary!`, which takes no `#[default]`.

use std::fmt;
use std::str::FromStr;

/// A name that is not one of a vocabulary's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} `{given}`; expected one of {}", expected.join(", "))]
pub struct UnknownName {
    /// What was being named ("reward mode", "suite", …).
    pub kind: &'static str,
    pub given: String,
    pub expected: Vec<&'static str>,
}

/// Defines a vocabulary enum: `Variant = "name": "help"` per line.
macro_rules! vocabulary {
    (
        $(#[$meta:meta])*
        $kind:literal, $vis:vis enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal : $help:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $name {
            $( #[doc = $help] $(#[$vmeta])* $variant ),+
        }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The name configs, checkpoints and the command line use.
            pub const fn name(self) -> &'static str {
                match self { $($name::$variant => $text),+ }
            }

            /// One line on what the value means (shown by `--help`).
            pub const fn help(self) -> &'static str {
                match self { $($name::$variant => $help),+ }
            }

            /// Every name, in declaration order.
            pub fn names() -> Vec<&'static str> {
                Self::ALL.iter().map(|v| v.name()).collect()
            }
        }

        impl FromStr for $name {
            type Err = UnknownName;
            fn from_str(s: &str) -> Result<Self, UnknownName> {
                Self::ALL.iter().copied().find(|v| v.name() == s).ok_or_else(|| UnknownName {
                    kind: $kind,
                    given: s.to_string(),
                    expected: Self::names(),
                })
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.pad(self.name())
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = <std::borrow::Cow<'de, str>>::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }

        #[cfg(feature = "clap")]
        impl clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                Self::ALL
            }
            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(clap::builder::PossibleValue::new(self.name()).help(self.help()))
            }
        }
    };
}

vocabulary! {
    /// Which return the policy is trained on (the paper's Table 1).
    "reward mode", pub enum RewardMode {
        Sparse = "sparse": "1 on the last steps of a successful trajectory",
        SubgoalSparse = "subgoal_sparse": "sparse plus 1 at every sub-goal step",
        DenseSingle = "dense_single": "the weighted dense total, as a scalar return",
        DenseFull = "dense_full": "the dense total and each weighted component, as a vector return",
    }
}

impl RewardMode {
    /// Whether the return is built from the dense components r1..r4.
    pub const fn is_dense(self) -> bool {
        matches!(self, RewardMode::DenseSingle | RewardMode::DenseFull)
    }

    /// Length of the return-to-go vector: the total, then (dense_full) one per component.
    pub const fn rtg_dim(self) -> usize {
        match self {
            RewardMode::DenseFull => 1 + RewardComponent::COUNT,
            _ => 1,
        }
    }

    /// The dataset column holding this mode's return-to-go (its first value is the total).
    pub const fn rtg_column(self) -> &'static str {
        use crate::columns;
        match self {
            RewardMode::Sparse => columns::RTG_SPARSE,
            RewardMode::SubgoalSparse => columns::RTG_SUBGOAL_SPARSE,
            RewardMode::DenseSingle | RewardMode::DenseFull => columns::RTG,
        }
    }

    /// The dataset column holding this mode's per-step reward.
    pub const fn reward_column(self) -> &'static str {
        use crate::columns;
        match self {
            RewardMode::Sparse => columns::SPARSE,
            RewardMode::SubgoalSparse => columns::SUBGOAL_SPARSE,
            RewardMode::DenseSingle | RewardMode::DenseFull => columns::REWARD,
        }
    }
}

vocabulary! {
    /// The components of the dense reward (paper §4.1). Their order is the order of the
    /// `reward.components` column, of every per-component array and of the dense_full RTG
    /// vector after its total.
    "reward component", pub enum RewardComponent {
        SubgoalAchievement = "r1": "sub-goal achievement: proprio MSE, image MSE, SSIM and ORB against the segment's goal",
        TaskProgress = "r2": "task progress: the fraction of sub-goals reached",
        Smoothness = "r3": "behaviour smoothness: minus joint speed, acceleration and action changes",
        Completion = "r4": "task completion: 1 when the episode succeeds",
    }
}

/// One value per reward component, in [`RewardComponent::ALL`] order.
pub type PerComponent<T> = [T; RewardComponent::COUNT];

impl RewardComponent {
    pub const COUNT: usize = Self::ALL.len();

    /// Position in every per-component array.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The paper's number i of r_i (1-based), as `--without i` takes it.
    pub const fn number(self) -> usize {
        self as usize + 1
    }

    /// The component r_i for the paper's number i.
    pub fn from_number(i: usize) -> Option<Self> {
        i.checked_sub(1).and_then(|k| Self::ALL.get(k).copied())
    }

    /// What it rewards, for tables and figures ("sub-goal achievement").
    pub fn title(self) -> &'static str {
        self.help().split(':').next().unwrap_or(self.name())
    }

    /// Its place in the dense_full RTG vector (after the total).
    pub const fn rtg_index(self) -> usize {
        1 + self.index()
    }
}

vocabulary! {
    /// How a predicted action chunk becomes actions at test time.
    "chunk execution", pub enum ChunkExecution {
        First = "first": "re-plan every step and execute the chunk's first action (GR-1's loop)",
        Chunk = "chunk": "execute the whole chunk open-loop, then re-plan",
        Ensemble = "ensemble": "ACT's temporal ensembling of every chunk's prediction for this step",
    }
}

vocabulary! {
    /// What the RTG head's targets are divided by. L_RTG is reported on the raw scale either
    /// way, so the loss weight λ keeps the paper's meaning.
    "RTG scale", pub enum RtgScale {
        Raw = "raw": "the returns themselves (the paper's scale)",
        DatasetMax = "dataset_max": "the dataset's largest |return-to-go| (Reinformer's normalisation)",
    }
}

impl Default for RtgScale {
    /// The paper's scale: a return in its own units lets the action decoder tell the modes
    /// apart (measured in docs/model.md, point 4).
    fn default() -> Self {
        RtgScale::Raw
    }
}

vocabulary! {
    /// A named reward configuration (`reinbot_reward::reward::RewardConfig::preset`).
    "reward preset", pub enum RewardPreset {
        Paper = "paper": "the paper's weights (0.1, 0.1, 0.01, 0.1), r3 on per-step differences",
        Ranked = "ranked": "ours: r3 in physical units, completion weighted 1.0, so the return ranks behaviour within a task",
        Reference = "reference": "ours: `ranked`, with r1's targets and r2's count taken from the nearest reference demo of the same task (its clean expert demos, else its successful episodes)",
        Untimed = "untimed": "ours: `ranked` with completion paid on a success's last steps only (weight 10), so the return-to-go ranks behaviour without counting down the time left",
        Discounted = "discounted": "ours: `untimed`, discounted at γ = 0.97 and not length-normalised, so an action that delays success lowers its own return-to-go (what advantage weighting needs)",
    }
}

vocabulary! {
    /// Where the sub-goals that r1 scores against and r2 counts come from.
    "sub-goal source", pub enum SubgoalSource {
        Own = "own": "detected in the episode itself (the paper): any trajectory achieves its own sub-goals",
        Reference = "reference": "the keyframes of the nearest reference demo of the same task and scene (`reference_pool`), reached in order (ours); episodes without one use their own",
    }
}

vocabulary! {
    /// What the action decoder is conditioned on besides the \[ACTION\] token.
    "RTG conditioning", pub enum RtgConditioning {
        Hidden = "hidden": "the RTG decoder's hidden layer (the paper)",
        Value = "value": "also an embedding of the return-to-go: the true one in training, the predicted one when acting (ours)",
        Outcome = "outcome": "also an embedding of the episode's outcome (1 success, 0 failure): the true one in training, the RTG head's upper-expectile success estimate when acting (ours)",
        Success = "success": "as `outcome` in training; when acting, the outcome of success (1) instead of the estimate, so that no prediction of failure can steer the actions (ours)",
    }
}

impl RtgConditioning {
    /// Whether the action decoder reads a value (a return or an outcome) besides ĝ_hidden.
    pub const fn reads_value(self) -> bool {
        !matches!(self, RtgConditioning::Hidden)
    }
}

vocabulary! {
    /// Which episodes serve as references for [`SubgoalSource::Reference`].
    "reference pool", pub enum ReferencePool {
        Auto = "auto": "a task's clean expert demos where the data label any, else its successful episodes",
        Experts = "experts": "clean (noise-free), successful expert demos only; a task without one uses its own sub-goals",
        Successes = "successes": "any successful episode of the task, labelled or not (what a robot's own data can say)",
    }
}

impl Default for ReferencePool {
    /// Labelled demos where there are any, so the simulator's data are rewarded as before;
    /// a robot's own data, which label none, still get references.
    fn default() -> Self {
        ReferencePool::Auto
    }
}

impl Default for SubgoalSource {
    /// The paper's.
    fn default() -> Self {
        SubgoalSource::Own
    }
}

impl Default for RtgConditioning {
    fn default() -> Self {
        RtgConditioning::Hidden
    }
}

vocabulary! {
    /// How RWR turns a step's discounted return into the weight of its action loss.
    "RWR weighting", pub enum RwrWeighting {
        Return = "return": "the discounted return itself, as the paper's appendix writes it (clipped at 0, batch mean 1)",
        Exponential = "exponential": "exp of the batch-standardised return (batch mean 1)",
    }
}

impl Default for RwrWeighting {
    fn default() -> Self {
        RwrWeighting::Return
    }
}

vocabulary! {
    /// What is trained.
    "variant", pub enum Variant {
        Reinbot = "reinbot": "RTG branch, expectile regression, its hidden layer conditioning the actions",
        Gr1 = "gr1": "the same network without the RTG branch (GR-1)",
        Rwr = "rwr": "GR-1 with the action loss weighted by the discounted return (RWR)",
    }
}

impl Variant {
    /// Whether the network has the RTG branch.
    pub const fn has_rtg(self) -> bool {
        matches!(self, Variant::Reinbot)
    }
}

vocabulary! {
    /// Which training stage, and so which episodes.
    "stage", pub enum Stage {
        Pretrain = "pretrain": "all episodes; instructions left empty where there are none",
        Finetune = "finetune": "language-annotated episodes only, from an earlier run",
    }
}

vocabulary! {
    /// The evaluation suites: the standard scene, or one thing changed out of distribution.
    "suite", pub enum Suite {
        Standard = "standard": "the training scene and instructions",
        UnseenInstructions = "unseen_instructions": "held-out paraphrases of every instruction",
        Background = "background": "another table colour and texture",
        Distractors = "distractors": "extra objects on the table",
        UnseenObjects = "unseen_objects": "blocks of unseen colours and shapes",
    }
}

impl Suite {
    /// Whether the suite changes the instructions rather than the scene.
    pub const fn heldout_instructions(self) -> bool {
        matches!(self, Suite::UnseenInstructions)
    }
}

vocabulary! {
    /// The four table layouts, as CALVIN's environments A–D: the same objects, with the
    /// cabinet and sliding door, the drawer, the button and LED and the switch and bulb in
    /// other places, and another table look. Training on some and evaluating on another is
    /// CALVIN's ABC→D split.
    "scene", pub enum SceneName {
        A = "A": "cabinet back left, switch back centre, drawer right, button front right; wooden table",
        B = "B": "A mirrored: cabinet back right, drawer left, button front left; grey striped table",
        C = "C": "as A with the drawer 5 cm forward and the button front left; blue table",
        D = "D": "as B with the drawer 5 cm forward and the button front right; dark checkered table",
    }
}

impl Default for SceneName {
    /// Scene A, the layout every dataset had before there were four.
    fn default() -> Self {
        SceneName::A
    }
}

vocabulary! {
    /// Where an episode came from. Mixed-quality training keys on it.
    "data source", pub enum Source {
        Expert = "expert": "scripted expert with an instruction",
        Noisy = "noisy": "expert under action noise (may fail)",
        Failed = "failed": "a rollout that failed (kept with its success flag)",
        Detour = "detour": "an expert demo that backs away before some moves and comes back (may fail)",
        Play = "play": "long expert task chains stored without instructions",
        Rollout = "rollout": "a learned policy's run through chains under action noise, successes and failures kept",
        Imported = "imported": "brought in from another format (LeRobot, CALVIN)",
    }
}

vocabulary! {
    /// A scripted, systematic way to fail a task: what a weak policy does (stall, miss, go the
    /// wrong way) and what averaged action noise is not. Recipes use it for cheap, policy-free
    /// failures.
    "failure mode", pub enum FailureMode {
        Stall = "stall": "approach the object, then stop short of it and hold still",
        Miss = "miss": "the motion from the pre-grasp on shifted by a constant offset, so the fingers miss the handle, knob, button or block",
        Sibling = "sibling": "the sibling task's motion (the other direction); tasks without a failing sibling miss instead",
    }
}

vocabulary! {
    /// What a camera is mounted on; it decides its augmentation and which simulator image it
    /// receives.
    "camera role", pub enum CameraRole {
        Static = "static": "a camera fixed in the scene",
        Gripper = "gripper": "a camera on the gripper or wrist",
    }
}

impl CameraRole {
    /// The role of a camera from its dataset key: a key naming the gripper or the wrist is
    /// the gripper camera; any other camera is fixed in the scene.
    pub fn of_key(key: &str) -> Self {
        let name = key.rsplit('.').next().unwrap_or(key).to_lowercase();
        if name.contains("gripper") || name.contains("wrist") {
            CameraRole::Gripper
        } else {
            CameraRole::Static
        }
    }

    /// The key reinbot's own datasets store this camera under.
    pub const fn key(self) -> &'static str {
        match self {
            CameraRole::Static => crate::columns::STATIC_CAMERA,
            CameraRole::Gripper => crate::columns::GRIPPER_CAMERA,
        }
    }

    /// Random-shift augmentation pad in pixels (GR-1: 10 static, 4 gripper).
    pub const fn shift_pad(self) -> usize {
        match self {
            CameraRole::Static => 10,
            CameraRole::Gripper => 4,
        }
    }
}

vocabulary! {
    /// How a gripper is commanded and sensed.
    "gripper kind", pub enum GripperKind {
        Binary = "binary": "two values, open and closed (e.g. CALVIN's +1 / -1)",
        Continuous = "continuous": "any value between closed and open (a width, a position, 0..1)",
    }
}

vocabulary! {
    /// Whether each episode succeeded, for the sparse return and completion.
    "success rule", pub enum SuccessRule {
        Recorded = "recorded": "as the data record it: a `next.success` column or reinbot's episode metadata (an error where there is neither)",
        LastFrame = "last_frame": "assume every episode succeeded at its last frame (demonstrations that all reach the goal)",
        Never = "never": "assume no episode succeeded (play or failure data)",
        FromReward = "from_reward": "an episode succeeds where its recorded `next.reward` reaches `success_threshold`",
    }
}

impl Default for SuccessRule {
    fn default() -> Self {
        SuccessRule::Recorded
    }
}

vocabulary! {
    /// How a camera whose aspect differs from the network's input keeps its aspect.
    "camera fit", pub enum CameraFit {
        Crop = "crop": "crop the centre to the input's aspect, then resize",
        Pad = "pad": "pad the short side with black to the input's aspect, then resize",
    }
}

impl Default for CameraFit {
    fn default() -> Self {
        CameraFit::Crop
    }
}

vocabulary! {
    /// What the advantage of an advantage-weighted action loss measures (**ours**).
    "advantage signal", pub enum AdvantageSignal {
        Return = "return": "the return-to-go against the RTG head's prediction, standardised per batch",
        Outcome = "outcome": "the episode's success against the head's predicted success",
    }
}

impl Default for AdvantageSignal {
    fn default() -> Self {
        AdvantageSignal::Return
    }
}

vocabulary! {
    /// Which entry of the RTG vector a return advantage measures (**ours**).
    "value component", pub enum ValueComponent {
        Total = "total": "the total return-to-go, which every reward mode has",
        R1 = "r1": "sub-goal achievement's return-to-go (dense_full only)",
        R2 = "r2": "task progress's return-to-go (dense_full only)",
        R3 = "r3": "behaviour smoothness's return-to-go (dense_full only)",
        R4 = "r4": "task completion's return-to-go (dense_full only)",
        Sum = "sum": "the sum over the whole RTG vector, total and parts (earlier rounds' choice)",
    }
}

impl Default for ValueComponent {
    fn default() -> Self {
        ValueComponent::Total
    }
}

vocabulary! {
    /// How a return advantage is estimated from the RTG head's predictions ĝ (**ours**).
    "advantage estimate", pub enum AdvantageEstimate {
        ReturnToGo = "return_to_go": "g_t − ĝ_t: the whole future's return against the head's value",
        OneStep = "one_step": "r_t + ĝ_{t+1} − ĝ_t within the window: what this step's action adds",
    }
}

impl Default for AdvantageEstimate {
    fn default() -> Self {
        AdvantageEstimate::ReturnToGo
    }
}

impl ValueComponent {
    /// The entry of the RTG vector [total, r1, r2, r3, r4] this component is; `None` for
    /// [`ValueComponent::Sum`].
    pub const fn index(self) -> Option<usize> {
        match self {
            ValueComponent::Total => Some(0),
            ValueComponent::R1 => Some(1),
            ValueComponent::R2 => Some(2),
            ValueComponent::R3 => Some(3),
            ValueComponent::R4 => Some(4),
            ValueComponent::Sum => None,
        }
    }
}

vocabulary! {
    /// Named network and training sizes.
    "preset", pub enum Preset {
        Tiny = "tiny": "tests: a network that trains in seconds",
        Small = "small": "CPU runs",
        Paper = "paper": "the published sizes (frozen MAE ViT-B/16, 47M trainable)",
    }
}

vocabulary! {
    /// How the cameras of a video-backed dataset are compressed (LeRobot v3's `video.codec`).
    "video codec", pub enum VideoCodec {
        Av1 = "av1": "AV1 with SVT-AV1, LeRobot's default (smallest files)",
        H264 = "h264": "H.264 with x264 (plays in every browser and viewer)",
    }
}

impl VideoCodec {
    /// The ffmpeg encoder that writes it.
    pub const fn ffmpeg_encoder(self) -> &'static str {
        match self {
            VideoCodec::Av1 => "libsvtav1",
            VideoCodec::H264 => "libx264",
        }
    }

    /// The encoder's speed preset: SVT-AV1's fastest (12, as LeRobot records it), x264's
    /// default.
    pub const fn ffmpeg_preset(self) -> &'static str {
        match self {
            VideoCodec::Av1 => "12",
            VideoCodec::H264 => "medium",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_valid_ones() {
        for m in RewardMode::ALL {
            assert_eq!(m.name().parse::<RewardMode>().unwrap(), *m);
            let json = serde_json::to_string(m).unwrap();
            assert_eq!(serde_json::from_str::<RewardMode>(&json).unwrap(), *m);
        }
        let e = "dense".parse::<RewardMode>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown reward mode `dense`; expected one of sparse, subgoal_sparse, dense_single, dense_full"
        );
        let e = serde_json::from_str::<Suite>("\"night\"").unwrap_err();
        assert!(
            e.to_string().contains("standard, unseen_instructions"),
            "{e}"
        );
    }

    #[test]
    fn reward_components_know_their_numbers_and_the_rtg_width_follows() {
        assert_eq!(RewardComponent::ALL.len(), RewardComponent::COUNT);
        for (i, c) in RewardComponent::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(RewardComponent::from_number(c.number()), Some(*c));
            assert_eq!(c.name(), format!("r{}", i + 1));
        }
        assert_eq!(RewardComponent::from_number(0), None);
        assert_eq!(
            RewardComponent::from_number(RewardComponent::COUNT + 1),
            None
        );
        assert_eq!(RewardMode::DenseFull.rtg_dim(), 5);
        assert_eq!(RewardMode::Sparse.rtg_dim(), 1);
    }

    #[test]
    fn camera_roles_come_from_the_key() {
        assert_eq!(
            CameraRole::of_key("observation.images.gripper"),
            CameraRole::Gripper
        );
        assert_eq!(
            CameraRole::of_key("observation.images.wrist_cam"),
            CameraRole::Gripper
        );
        assert_eq!(
            CameraRole::of_key("observation.images.static"),
            CameraRole::Static
        );
        assert_eq!(
            CameraRole::of_key("observation.images.top"),
            CameraRole::Static
        );
        for r in CameraRole::ALL {
            assert_eq!(CameraRole::of_key(r.key()), *r);
        }
    }
}
