//! One study row trained: pre-training on all data, then fine-tuning on the annotated
//! episodes (or, for "annotated data" rows, fine-tuning alone for both budgets).

use std::path::{Path, PathBuf};

use reinbot_core::Stage;
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_train::{TrainConfig, TrainOptions, TrainOverrides, train};

use crate::{Row, StudyConfig, StudyError};

/// The run config of one stage of `row`, before it is fitted to the dataset: the preset's,
/// changed by the row and then by the study's stage, seed and budget.
fn stage_config(
    row: &Row,
    cfg: &StudyConfig,
    data: &Path,
    stage: Stage,
    out: PathBuf,
    steps: usize,
) -> Result<TrainConfig, StudyError> {
    let mut t = TrainConfig::for_preset(cfg.preset, data, &out);
    row.train.apply(&mut t)?;
    TrainOverrides {
        stage: Some(stage),
        seed: Some(cfg.seed),
        batch: Some(cfg.batch),
        steps: Some(steps),
        warmup_epochs: Some(0.0),
        checkpoint_every: Some(steps.max(1)),
        val_every: Some((steps / 4).max(1)),
        val_windows: Some(64),
        ..Default::default()
    }
    .apply(&mut t)?;
    Ok(t)
}

/// `t` fitted to the dataset at `data`, with the study's cameras and scene state.
fn fitted(mut t: TrainConfig, cfg: &StudyConfig, data: &Path) -> Result<TrainConfig, StudyError> {
    let ds = LeRobotDataset::open(data)?;
    t.fit_to_dataset(&ds)?;
    t.use_cameras(&cfg.cameras)?;
    if cfg.scene_state {
        t.use_scene_state(&ds)?;
    }
    Ok(t)
}

/// Trains a stage unless its final model is already there (and `force` is off).
fn run_stage(t: &TrainConfig, cfg: &StudyConfig) -> Result<(), StudyError> {
    if t.out.join("model").join("model.safetensors").exists() && !cfg.force {
        return Ok(());
    }
    let _ = std::fs::remove_dir_all(&t.out);
    let s = train(
        t,
        &TrainOptions {
            progress: cfg.progress,
            device: cfg.device.clone(),
            ..Default::default()
        },
    )?;
    tracing::info!(
        "  {} steps in {:.0} s ({:.1} samples/s), loss {:.3} → {:.3}",
        s.steps,
        s.seconds,
        s.samples_per_s,
        s.losses.first().copied().unwrap_or(f32::NAN),
        s.losses.last().copied().unwrap_or(f32::NAN)
    );
    Ok(())
}

/// Trains `row` under `dir`; the run directory of its final model.
pub(crate) fn train_row(
    row: &Row,
    cfg: &StudyConfig,
    data: &Path,
    dir: &Path,
) -> Result<PathBuf, StudyError> {
    let mut last = None;
    if !row.annotated_only && cfg.pretrain_steps > 0 {
        let stage = stage_config(
            row,
            cfg,
            data,
            Stage::Pretrain,
            dir.join("pretrain"),
            cfg.pretrain_steps,
        )?;
        let t = fitted(stage, cfg, data)?;
        tracing::info!("{}: pre-training on all data", row.name);
        run_stage(&t, cfg)?;
        last = Some(t.out.clone());
    }
    let finetune_steps = if row.annotated_only {
        cfg.pretrain_steps + cfg.finetune_steps
    } else {
        cfg.finetune_steps
    };
    if finetune_steps > 0 {
        let stage = stage_config(
            row,
            cfg,
            data,
            Stage::Finetune,
            dir.join("finetune"),
            finetune_steps,
        )?;
        let mut t = fitted(stage, cfg, data)?;
        t.init_from = last.clone();
        tracing::info!("{}: fine-tuning on annotated data", row.name);
        run_stage(&t, cfg)?;
        last = Some(t.out.clone());
    }
    last.ok_or_else(|| StudyError::Config("nothing to train: both step counts are 0".into()))
}
