//! Collection from the simulator and training windows over the result.

use std::collections::BTreeSet;

use reinbot_data::Source;
use reinbot_data::collect::{
    BuiltInRecipe, GRIPPER_CAMERA, Recipe, RecipeSource, STATIC_CAMERA, collect,
};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_data::summary::summarise;
use reinbot_data::window::{WindowLoader, WindowSpec};

fn tiny() -> Recipe {
    let mut r = Recipe::built_in(BuiltInRecipe::Tiny);
    r.sim.static_camera = [32, 32];
    r.sim.gripper_camera = [16, 16];
    r
}

#[test]
fn collection_mixes_sources_and_is_the_same_for_any_number_of_workers() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let s1 = collect(&tiny(), &a, 1, false, &|_, _| {}).unwrap();
    let s2 = collect(&tiny(), &b, 2, false, &|_, _| {}).unwrap();
    assert_eq!(s1.written, s2.written);
    let (da, db) = (
        LeRobotDataset::open(&a).unwrap(),
        LeRobotDataset::open(&b).unwrap(),
    );
    for i in 0..da.num_episodes() {
        assert_eq!(
            da.read_episode(i).unwrap(),
            db.read_episode(i).unwrap(),
            "episode {i}"
        );
    }
    let sources: BTreeSet<Source> = (0..da.num_episodes())
        .map(|i| da.episode_meta(i).source)
        .collect();
    assert!(
        sources.contains(&Source::Expert) && sources.contains(&Source::Play),
        "{sources:?}"
    );
    assert!(
        sources.contains(&Source::Failed),
        "noise 0.5 rollouts fail sometimes: {sources:?}"
    );
    for i in 0..da.num_episodes() {
        let ep = da.read_episode(i).unwrap();
        let m = &ep.meta;
        assert_eq!(
            m.source == Source::Expert,
            !ep.instruction.is_empty(),
            "only the clean expert demonstrations are annotated (the recipe's default)"
        );
        assert_eq!(ep.images[STATIC_CAMERA][0].width, 32);
        assert_eq!(ep.images[GRIPPER_CAMERA][0].width, 16);
        assert_eq!(ep.columns["observation.state"].dim(), 12);
        assert_eq!(ep.columns["observation.environment_state"].dim(), 24);
        assert_eq!(ep.columns["action"].dim(), 5);
        if m.source != Source::Play {
            assert_eq!(
                m.subgoals.last().copied(),
                Some(ep.len() as u32 - 1),
                "the last step is a sub-goal"
            );
        }
    }
    let summary = summarise(&da).unwrap();
    assert_eq!(summary.episodes, da.num_episodes());
    let rate = summary.success_rate.expect("collected data record success");
    assert!(rate > 0.5 && rate < 1.0, "{rate}");
    assert_eq!(summary.annotated["expert"], summary.sources["expert"]);
    assert_eq!(summary.annotated.get("noisy").copied().unwrap_or(0), 0);
    // A recipe can annotate the noisy rollouts too.
    let mut noisy_too = tiny();
    noisy_too.annotated = vec![Source::Expert, Source::Noisy];
    let n = tmp.path().join("n");
    collect(&noisy_too, &n, 2, false, &|_, _| {}).unwrap();
    let s = summarise(&LeRobotDataset::open(&n).unwrap()).unwrap();
    assert_eq!(s.annotated["noisy"], s.sources["noisy"]);
    // Another seed gives other episodes.
    let mut other = tiny();
    other.seed = 9;
    let c = tmp.path().join("c");
    collect(&other, &c, 2, false, &|_, _| {}).unwrap();
    assert_ne!(
        LeRobotDataset::open(&c).unwrap().read_episode(0).unwrap(),
        da.read_episode(0).unwrap()
    );
}

#[test]
fn windows_pad_history_and_chunks_with_masks_and_respect_the_memory_budget() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    collect(&tiny(), &root, 2, false, &|_, _| {}).unwrap();
    let spec = WindowSpec {
        history: 4,
        chunk: 3,
        future: 2,
    };
    let ds = LeRobotDataset::open(&root).unwrap();
    let frames = ds.num_frames();
    let loader = WindowLoader::new(ds, spec, usize::MAX, |_| true);
    assert_eq!(loader.len(), frames);

    let first = loader.window(0).unwrap();
    assert_eq!(first.t, 0);
    assert_eq!(first.history, vec![None, None, None, Some(0)]);
    let (state, mask) = first.column("observation.state").unwrap();
    assert_eq!(mask, vec![false, false, false, true]);
    assert!(state[..36].iter().all(|v| *v == 0.0));
    assert_eq!(
        &state[36..],
        first.episode.columns["observation.state"].row(0).as_slice()
    );
    let (acts, amask) = first.chunks("action").unwrap();
    assert_eq!(acts.len(), 4 * 3 * 5);
    assert_eq!(&amask[9..], &[true, true, true]);
    assert_eq!(
        &acts[45..50],
        first.episode.columns["action"].row(0).as_slice()
    );
    assert_eq!(
        &acts[50..55],
        first.episode.columns["action"].row(1).as_slice()
    );

    // The last step of the first episode: chunks run past the end, the future frame too.
    let len = first.episode.len();
    let last = loader.window(len - 1).unwrap();
    assert_eq!(
        last.history,
        vec![Some(len - 4), Some(len - 3), Some(len - 2), Some(len - 1)]
    );
    let (_, amask) = last.chunks("action").unwrap();
    assert_eq!(&amask[9..], &[true, false, false]);
    assert_eq!(
        last.future_frames(),
        vec![Some(len - 2), Some(len - 1), None, None]
    );

    // A budget smaller than two episodes keeps at most one and re-reads from disk.
    let ds = LeRobotDataset::open(&root).unwrap();
    let one = {
        let e = ds.read_episode(0).unwrap();
        e.images
            .values()
            .flatten()
            .map(|i| i.data.len())
            .sum::<usize>()
            + 100_000
    };
    let small = WindowLoader::new(ds, spec, one, |_| true);
    let n_eps = small.dataset().num_episodes();
    for i in (0..small.len()).step_by(7) {
        small.window(i).unwrap();
        assert!(small.cached_bytes() <= one);
    }
    for i in (0..small.len()).step_by(7) {
        small.window(i).unwrap();
    }
    assert!(
        small.disk_reads() > n_eps,
        "a pass after eviction reads again ({} reads)",
        small.disk_reads()
    );

    // Fine-tuning keeps only annotated episodes.
    let ds = LeRobotDataset::open(&root).unwrap();
    let annotated: Vec<bool> = ds
        .episodes()
        .iter()
        .map(|e| !e.tasks[0].is_empty())
        .collect();
    let ft = WindowLoader::new(ds, spec, usize::MAX, |i| annotated[i]);
    assert!(ft.len() < frames);
    for i in (0..ft.len()).step_by(11) {
        assert!(!ft.window(i).unwrap().episode.instruction.is_empty());
    }
}

#[test]
fn the_auto_cache_budget_holds_the_whole_dataset_so_a_second_pass_reads_nothing() {
    use reinbot_data::cache_budget::{auto_budget, decoded_bytes};
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    collect(&tiny(), &root, 3, false, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&root).unwrap();
    let estimate = decoded_bytes(&ds, |_| true, |_| true);
    let budget = auto_budget(estimate, Some(usize::MAX / 4));
    let loader = WindowLoader::new(ds, WindowSpec::default(), budget, |_| true);
    for pass in 0..2 {
        for i in (0..loader.len()).step_by(5) {
            loader.window(i).unwrap();
        }
        assert_eq!(
            loader.disk_reads(),
            loader.dataset().num_episodes(),
            "pass {pass}: every episode read once"
        );
    }
    // The estimate from info.json is what the decoded episodes really take.
    let held = loader.cached_bytes() as f64;
    assert!(
        (held / estimate as f64 - 1.0).abs() < 0.05,
        "estimated {estimate} bytes, the cache holds {held}"
    );
    // Only the kept episodes count.
    let first_only = decoded_bytes(loader.dataset(), |i| i == 0, |_| true);
    let len0 = loader.dataset().episodes()[0].length;
    assert_eq!(first_only, estimate / loader.len() * len0);

    // Skipping a camera reads the episode without it, and the estimate drops by its pixels.
    let ds = LeRobotDataset::open(&root).unwrap();
    let blind = |k: &str| k != STATIC_CAMERA && k != GRIPPER_CAMERA;
    let without = decoded_bytes(&ds, |_| true, blind);
    let skip = WindowLoader::new(ds, WindowSpec::default(), budget, |_| true)
        .skipping([STATIC_CAMERA.to_string(), GRIPPER_CAMERA.to_string()]);
    let w = skip.window(skip.len() - 1).unwrap();
    let full = skip.dataset().read_episode(w.episode_index).unwrap();
    assert!(!full.images.is_empty());
    assert!(w.episode.images.is_empty(), "{:?}", w.episode.images.keys());
    assert_eq!(
        w.episode.columns, full.columns,
        "the other features are read as before"
    );
    assert_eq!(w.episode.meta, full.meta);
    let held = skip.cached_bytes();
    let estimated = without / skip.len() * full.len();
    assert!(
        held.abs_diff(estimated) < 512,
        "one blind episode: {held} bytes held, {estimated} estimated"
    );
}

#[test]
fn the_articulated_recipe_file_is_the_builtin_written_out() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recipes/articulated.toml");
    let file = Recipe::from_toml(&path).unwrap();
    assert_eq!(file, Recipe::built_in(BuiltInRecipe::Articulated));
    let demo = Recipe::from_toml(&path.with_file_name("demo.toml")).unwrap();
    assert_eq!(demo, Recipe::built_in(BuiltInRecipe::Demo));
    let calvin = Recipe::from_toml(&path.with_file_name("calvin.toml")).unwrap();
    assert_eq!(calvin, Recipe::built_in(BuiltInRecipe::Calvin));
    // Its tasks make CALVIN chains of five (eight categories).
    let tasks = file.task_list();
    let categories: std::collections::BTreeSet<String> =
        tasks.iter().map(|t| t.category()).collect();
    assert_eq!(categories.len(), 8);
    // Every recipe file in the repository parses and names known tasks.
    for entry in std::fs::read_dir(path.parent().unwrap()).unwrap() {
        let path = entry.unwrap().path();
        let recipe = Recipe::from_toml(&path).unwrap();
        assert!(!recipe.task_list().is_empty(), "{}", path.display());
    }
}

#[test]
fn a_recipe_is_checked_before_any_job_is_planned() {
    let demo = Recipe::built_in(BuiltInRecipe::Demo);
    // 32 home-pose demos, 64 noisy, 48 failures, 12 expert and 10 play chains.
    assert_eq!(demo.job_count().unwrap(), 166);
    // Counts whose product does not fit, or would not fit in memory, are refused by name.
    let text = "tasks = [\"open_drawer\"]\nnoisy_per_task = 9223372036854775807\n";
    let e = Recipe::from_toml_str(text, "huge.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("huge.toml") && e.contains("more than 10000000 jobs"),
        "{e}"
    );
    let e = Recipe::from_toml_str("sloppiness = nan\n", "nan.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("nan.toml") && e.contains("sloppiness"), "{e}");
    let e = Recipe::from_toml_str("tasks = [\"fly\"]\n", "t.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown task `fly`"), "{e}");
}

#[test]
fn the_two_mode_recipe_holds_clean_successes_and_scripted_failures_under_one_instruction() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recipes/two_mode.toml");
    let mut recipe = Recipe::from_toml(&path).unwrap();
    assert_eq!(recipe, Recipe::built_in(BuiltInRecipe::TwoMode));
    recipe.sim.static_camera = [32, 32];
    recipe.sim.gripper_camera = [16, 16];
    recipe.expert_per_task = 3;
    recipe.failed_per_task = 3;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("two_mode");
    collect(&recipe, &out, 0, false, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&out).unwrap();
    assert_eq!(ds.num_episodes(), 6);
    for i in 0..6 {
        let ep = ds.read_episode(i).unwrap();
        let expert = i < 3;
        assert_eq!(
            ep.meta.source,
            if expert {
                Source::Expert
            } else {
                Source::Failed
            }
        );
        assert_eq!(ep.meta.success, expert, "episode {i}");
        assert_eq!(ep.meta.sim_task, "open_drawer");
        assert!(!ep.instruction.is_empty(), "both modes are annotated");
    }
}

#[test]
fn the_detours_recipe_holds_clean_and_detoured_demos_under_one_instruction() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recipes/detours.toml");
    let mut recipe = Recipe::from_toml(&path).unwrap();
    assert_eq!(recipe, Recipe::built_in(BuiltInRecipe::Detours));
    recipe.sim.static_camera = [32, 32];
    recipe.sim.gripper_camera = [16, 16];
    recipe.expert_per_task = 2;
    recipe.detour_per_task = 4;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("detours");
    collect(&recipe, &out, 0, false, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&out).unwrap();
    assert_eq!(ds.num_episodes(), 6);
    let (mut clean_len, mut detour_len) = (0, 0);
    for i in 0..6 {
        let ep = ds.read_episode(i).unwrap();
        let clean = i < 2;
        let source = if clean {
            Source::Expert
        } else {
            Source::Detour
        };
        assert_eq!(ep.meta.source, source, "episode {i}");
        assert!(!ep.instruction.is_empty(), "both kinds are annotated");
        if clean {
            clean_len += ep.len();
        } else {
            detour_len += ep.len();
        }
    }
    // Four detoured demos against two clean ones: per episode, the detours take longer.
    assert!(detour_len > 2 * clean_len, "{detour_len} vs {clean_len}");
    let bad = "detour_per_task = 1\ndetours = { probability = 2.0, length = 0.06 }\n";
    let e = Recipe::from_toml_str(bad, "d.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("d.toml") && e.contains("`detours.probability`"),
        "{e}"
    );
}

/// Expert chains give annotated demos that start where the previous task ended, not at home:
/// the starts a policy meets from a chain's second task on.
#[test]
fn expert_chains_store_each_subtask_as_an_annotated_demo_from_where_the_last_one_ended() {
    let mut recipe = Recipe::built_in(BuiltInRecipe::Demo);
    recipe.sim.static_camera = [32, 32];
    recipe.sim.gripper_camera = [16, 16];
    recipe.expert_per_task = 0;
    recipe.noisy_per_task = 0;
    recipe.failed_per_task = 0;
    recipe.play_chains = 0;
    recipe.expert_chains = 2;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("chains");
    collect(&recipe, &out, 0, false, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&out).unwrap();
    assert!(
        ds.num_episodes() >= 8,
        "two chains of five, the expert rarely fails"
    );
    let tasks = recipe.task_list();
    let (mut from_home, mut elsewhere) = (0, 0);
    let home = ds.read_episode(0).unwrap();
    let home_state = home.f32("observation.state").unwrap().1[..12].to_vec();
    for i in 0..ds.num_episodes() {
        let ep = ds.read_episode(i).unwrap();
        assert!(
            tasks.iter().any(|t| t.name() == ep.meta.sim_task),
            "{}",
            ep.meta.sim_task
        );
        if ep.meta.success {
            assert_eq!(ep.meta.source, Source::Expert);
            assert!(!ep.instruction.is_empty(), "chain subtasks are annotated");
        } else {
            assert_eq!(ep.meta.source, Source::Failed);
        }
        let first = &ep.f32("observation.state").unwrap().1[..12];
        let moved = first
            .iter()
            .zip(&home_state)
            .any(|(a, b)| (a - b).abs() > 1e-3);
        if moved {
            elsewhere += 1;
        } else {
            from_home += 1;
        }
    }
    assert_eq!(from_home, 2, "each chain starts at home, once");
    assert!(elsewhere >= 6, "{elsewhere} subtasks start away from home");
}

#[test]
fn recipe_parts_are_collected_in_their_scenes_and_recorded_with_them() {
    use reinbot_core::SceneName::{A, C, D};
    let recipe = Recipe {
        tasks: vec![reinbot_sim::Task::OpenDrawer, reinbot_sim::Task::TurnOnLed],
        expert_per_task: 1,
        noisy_per_task: 1,
        noise_levels: vec![0.1],
        failed_per_task: 0,
        play_chains: 1,
        play_episode_len: 400,
        scenes: vec![A, C],
        low_quality_scenes: vec![D],
        ..Recipe::built_in(BuiltInRecipe::Tiny)
    };
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    collect(&recipe, &root, 2, false, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&root).unwrap();
    let metas: Vec<_> = (0..ds.num_episodes()).map(|i| ds.episode_meta(i)).collect();
    let count = |source: Source, scene| {
        metas
            .iter()
            .filter(|m| m.source == source && m.scene == scene)
            .count()
    };
    // Two tasks, one clean demo each, in A and in C; the noisy ones only in D.
    assert_eq!((count(Source::Expert, A), count(Source::Expert, C)), (2, 2));
    assert_eq!(count(Source::Expert, D), 0);
    let noisy_in_d = metas
        .iter()
        .filter(|m| m.scene == D && m.noise > 0.0)
        .count();
    assert_eq!(noisy_in_d, 2);
    assert!(metas.iter().all(|m| m.noise == 0.0 || m.scene == D));
    // One play chain per clean scene.
    assert!(count(Source::Play, A) >= 1 && count(Source::Play, C) >= 1);
    let summary = summarise(&ds).unwrap();
    let in_d: usize = summary
        .parts
        .iter()
        .filter(|p| p.scene == D)
        .map(|p| p.episodes)
        .sum();
    assert_eq!(in_d, 2);
}

#[test]
fn every_built_in_recipe_is_its_file() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../recipes");
    for which in BuiltInRecipe::ALL {
        let file = Recipe::from_toml(&dir.join(format!("{}.toml", which.name()))).unwrap();
        assert_eq!(file, Recipe::built_in(which), "{which:?}");
        let source: RecipeSource = which.name().parse().unwrap();
        assert_eq!(source, RecipeSource::BuiltIn(which));
        assert_eq!(source.load().unwrap(), file);
    }
    let typo: RecipeSource = "tinny".parse().unwrap();
    let e = typo.load().unwrap_err().to_string();
    assert!(e.contains("`tinny`") && e.contains("two_mode"), "{e}");
    let path = dir.join("tiny.toml");
    let file: RecipeSource = path.display().to_string().parse().unwrap();
    assert_eq!(file, RecipeSource::File(path));
    assert_eq!(file.load().unwrap(), Recipe::built_in(BuiltInRecipe::Tiny));
}
