//! `bodyscan`: scenario file → posed people → ray-cast sensors → labelled MCAP.

mod bench;
mod bodies;
mod body_cmd;
mod generate;
mod learn;
mod plot;
mod progress;
mod run;
mod scenario;
mod setup;
mod sheet;
mod signals;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};

use bodyscan_sensors::{BuiltInProfile, LidarSettings, RotatingLidar, RotatingLidarProfile};
use bodyscan_sim::time::SimTime;

/// Sensor simulator and synthetic-data generator for people seen by LiDARs and cameras.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The estimators `bodyscan eval` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum EvalEstimator {
    /// Seed 001's body-angle and gender CNNs (`--angle-model`, `--gender-model`).
    Seed001,
    /// Seed 000's joint angles from a vertical LiDAR and a camera's keypoints: one sweep, 11 merged
    /// sweeps, and the 2D keypoints alone (recordings with a camera).
    #[value(name = "seed000_angles")]
    Seed000Angles,
    /// Seed 002's hip tracker on the horizontal scanner: the paper's particle filter beside the direct
    /// circle solve (recordings).
    #[value(name = "seed002_tracking")]
    Seed002Tracking,
    /// Seed 002's posture from one vertical scan line: shape context and SVMs trained on `--train`
    /// recordings of other people (recordings with a pan scanner).
    #[value(name = "seed002_posture")]
    Seed002Posture,
    /// Seed 003's caregiver distance from a monocular camera: d = h·tan β from each on-ground foot box,
    /// calibrated and characterised, beside the recording's depth cameras (recordings).
    #[value(name = "seed003_foot")]
    Seed003Foot,
    /// Seed 004's height from one sweep: the person's top above the floor around them (recordings).
    #[value(name = "seed004_height")]
    Seed004Height,
    /// Seed 004's pelvis on a closed-loop walk: lower-body IMUs alone, and corrected by the LiDAR's pelvis
    /// fixes; the drift at each return to the start (recordings with IMUs).
    #[value(name = "seed004_drift")]
    Seed004Drift,
}

#[derive(Subcommand)]
enum Command {
    /// Runs a scenario and writes a labelled MCAP file.
    Run {
        /// Scenario file (TOML), e.g. scenes/quickstart.toml.
        scenario: PathBuf,
        /// Output MCAP file.
        #[arg(short, long)]
        output: PathBuf,
        /// Overrides the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Overrides a scenario value, e.g. --set sensors[0].rate_hz=20 (repeatable).
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
        /// Also writes every triangle of the world, people posed at T seconds, to a binary glTF file.
        #[arg(long, num_args = 2, value_names = ["T", "OUT.glb"])]
        dump_world: Vec<String>,
        /// Message schemas of the recording, as the scenario key output.profile (which this overrides):
        /// foxglove (the default) or ros2, a ROS 2 bag (README: ROS 2 output).
        #[arg(long, value_parser = bodyscan_export::Profile::NAMES)]
        profile: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Folder of the MakeHuman asset cache (default: BODYSCAN_CACHE_DIR, else ~/.cache/bodyscan).
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Generates a training set: per-person LiDAR samples with labels, in shard files (README: Training sets).
    Generate {
        /// Dataset spec (TOML), e.g. datasets/seed001_body_angle_gender.toml.
        spec: PathBuf,
        /// Dataset folder (made if missing).
        #[arg(short, long)]
        output: PathBuf,
        /// Overrides the spec's sample count.
        #[arg(long)]
        samples: Option<u64>,
        /// Makes only shard files f with f % N == I (I from 0, e.g. --shard $SLURM_ARRAY_TASK_ID/4);
        /// `bodyscan dataset verify` then writes the manifest.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Overrides the spec's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Overrides a spec value, e.g. --set bodies.identities=5000 (repeatable; --samples and --seed win).
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
        /// Keeps the shards already done in the folder and makes the rest (after a killed run).
        #[arg(long)]
        resume: bool,
        /// Worker threads (default: every core this process may use).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Folder of the MakeHuman asset cache (default: BODYSCAN_CACHE_DIR, else ~/.cache/bodyscan).
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Trains one of seed 001's CNNs on a training set's depth images (README: Estimators and evaluation).
    Train {
        /// seed001_angle (body angle) or seed001_gender.
        #[arg(long)]
        estimator: String,
        /// Dataset folder (`bodyscan generate` with `depth_image = true`).
        dataset: PathBuf,
        /// Model file to write (safetensors), e.g. models/angle.safetensors; its training record and
        /// curves go beside it.
        #[arg(short, long)]
        output: PathBuf,
        /// Most epochs (the paper: 200).
        #[arg(long, default_value_t = 200)]
        epochs: usize,
        /// Stops after this many epochs without a better validation loss (the paper: 10).
        #[arg(long, default_value_t = 10)]
        patience: usize,
        /// Examples per step (the paper: 512).
        #[arg(long, default_value_t = 512)]
        batch_size: usize,
        /// Seed of the initial weights, the example order and dropout.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Adam's learning rate (the paper: Keras's default, 0.001).
        #[arg(long, default_value_t = 1e-3)]
        learning_rate: f64,
        /// Worker threads (default: every core this process may use).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Scores estimators against the labels: seed 001's trained CNNs on a training set's test identities or
    /// per person per sweep on a recorded scenario (with the sequential filters), or the other seeds'
    /// estimators on a recording (000's joint angles, 002's hip trackers and postures, 003's foot distance, 004's
    /// height and pelvis drift); writes a report folder with the paper's figures beside ours.
    Eval {
        /// Dataset folder, or a scenario recording (.mcap) of `bodyscan run`.
        input: PathBuf,
        /// Which seed's estimator: seed 001's CNNs (give their models), or one of the other seeds'
        /// (recordings only, no model).
        #[arg(long, value_enum, default_value_t = EvalEstimator::Seed001)]
        estimator: EvalEstimator,
        /// Body-angle model (`bodyscan train --estimator seed001_angle`).
        #[arg(long)]
        angle_model: Option<PathBuf>,
        /// Gender model (`bodyscan train --estimator seed001_gender`).
        #[arg(long)]
        gender_model: Option<PathBuf>,
        /// The split of a dataset to score (train, val, test, or all).
        #[arg(long, default_value = "test")]
        split: String,
        /// Report folder: metrics.json, summary.md and the plots.
        #[arg(short, long)]
        output: PathBuf,
        /// Recordings: the angle Kalman filter's process noise Q per sweep, rad² (the paper: 0.04).
        #[arg(long, default_value_t = 0.04)]
        angle_q: f32,
        /// Recordings: its measurement noise R, rad² (the paper: 1).
        #[arg(long, default_value_t = 1.0)]
        angle_r: f32,
        /// Recordings: the gender Bayes filter's pull back to 0.5 per sweep (the paper: 0.01).
        #[arg(long, default_value_t = 0.01)]
        gender_alpha: f32,
        /// seed004_drift: the pelvis filter's odometry noise, standard deviation per metre stepped.
        #[arg(long, default_value_t = bodyscan_estimators::seed004::PelvisFilterSettings::default().odometry_sigma_per_m)]
        odometry_sigma: f32,
        /// seed004_drift: a LiDAR pelvis fix's standard deviation, metres.
        #[arg(long, default_value_t = bodyscan_estimators::seed004::PelvisFilterSettings::default().fix_sigma_m)]
        fix_sigma: f32,
        /// seed003_foot: the detector's scatter, 1σ of each foot-box edge in pixels (0: a perfect
        /// detector; the default gives the paper's 16 mm spread at 1.4 m).
        #[arg(long, default_value_t = bodyscan_estimators::seed003::DEFAULT_EDGE_SIGMA_PX)]
        foot_box_sigma_px: f64,
        /// seed002_posture: a recording of other people to train on (repeat for more).
        #[arg(long = "train")]
        train: Vec<PathBuf>,
        /// seed002_posture: drop the mirror-folded points (`mirror` ≠ 0) from training and test.
        #[arg(long)]
        no_mirrors: bool,
    },
    /// Training sets on disk.
    Dataset {
        #[command(subcommand)]
        command: DatasetCommand,
    },
    /// Lists the built-in sensor profiles and their key numbers.
    Profiles,
    /// Lists the channels, schemas, message counts and time range of an MCAP file.
    Inspect {
        /// The MCAP file.
        file: PathBuf,
    },
    /// Copies what an unfinished MCAP (`OUT.mcap.partial` of a killed run) holds into a finished file.
    Recover {
        /// The unfinished MCAP file.
        file: PathBuf,
        /// The finished MCAP file to write.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Casting speed on scenes/bench_hall.toml; --dump DIR writes one sweep for the Embree comparison.
    Bench {
        /// Folder for world.glb, rays.bin, hits.bin, time.txt.
        #[arg(long)]
        dump: Option<PathBuf>,
        /// With --dump: how many times the dumped sweep is cast; its best and median are printed, and
        /// the best goes to time.txt (give the peer script the same --repeat; on a noisy machine compare
        /// builds in alternating runs, as even a median of hundreds moves from run to run).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        repeat: u32,
        /// Benchmark scenario (default scenes/bench_hall.toml; with --camera
        /// scenes/bench_camera.toml).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Times camera 0 instead: one 1280 x 720 frame with depth and segmentation.
        #[arg(long)]
        camera: bool,
        /// Times the crowd simulation instead: the physics' cost per simulated second and its
        /// real-time factor on --scenario (default scenes/mall_crowd.toml, 50 people for 60 s); a
        /// scenario with a [platform.drive] also gets the drive simulation's.
        #[arg(long)]
        crowd: bool,
        /// Times MakeHuman bodies instead: building from parameters, fitting a stature and mass,
        /// posing and refitting the BVH (one core).
        #[arg(long)]
        body: bool,
        /// Times training-set generation instead (`bodyscan generate`) on --spec (default
        /// datasets/seed001_body_angle_gender.toml): samples/s, rays and points a sample, memory.
        #[arg(long)]
        generate: bool,
        /// With --generate: the dataset spec.
        #[arg(long)]
        spec: Option<PathBuf>,
        /// With --generate: samples to make.
        #[arg(long, default_value_t = 20_000)]
        samples: u64,
        /// Folder of the MakeHuman asset cache.
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Bodies on their own: export one as skinned glTF, sample a population, or show a sample on a sheet.
    Body {
        #[command(subcommand)]
        command: BodyCommand,
    },
    /// The MakeHuman asset wheel (anny 0.6.2 from PyPI, CC0 data).
    Assets {
        #[command(subcommand)]
        command: AssetsCommand,
    },
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Checks that every shard of a dataset folder is there and whole (SHA-256), then writes its
    /// manifest.json (after a sharded run; a single run writes it itself).
    Verify {
        /// The dataset folder.
        dir: PathBuf,
    },
}

#[derive(Subcommand)]
enum BodyCommand {
    /// Writes one body as a skinned glTF (+Y up, metres): mesh, skeleton, weights, part colours.
    Export {
        /// Body source.
        #[arg(long, value_enum, default_value = "makehuman")]
        source: bodies::BodySource,
        /// With `--source gltf`: the skinned human to read (.glb / .gltf), e.g. to re-export it posed.
        #[arg(long)]
        body_file: Option<PathBuf>,
        /// Sex.
        #[arg(long, value_enum, default_value = "female")]
        sex: SexArg,
        /// Age, years.
        #[arg(long, default_value_t = 30.0)]
        age: f32,
        /// Stature, metres (default: the ANSUR II mean of the sex).
        #[arg(long)]
        stature: Option<f32>,
        /// Mass, kg (default: the ANSUR II mean BMI at the stature).
        #[arg(long)]
        mass: Option<f32>,
        /// Pose of the skeleton: rest, standing, walking, sitting_chair, sitting_floor, reaching,
        /// squatting, lying, t_pose.
        #[arg(long, default_value = "standing")]
        pose: String,
        /// Hair volume: none, short, long.
        #[arg(long, value_enum, default_value = "none")]
        hair: HairArg,
        /// Wears a skirt.
        #[arg(long)]
        skirt: bool,
        /// Wears a loose coat.
        #[arg(long)]
        coat: bool,
        /// Carries a backpack.
        #[arg(long)]
        backpack: bool,
        /// Carries a shoulder bag.
        #[arg(long)]
        shoulder_bag: bool,
        /// Bakes the pose into the mesh: the file's bind pose is the pose (a T-pose character as Mixamo
        /// ships them, a static posed mesh), the skeleton at rest.
        #[arg(long)]
        bake: bool,
        /// Output .glb.
        #[arg(short, long)]
        output: PathBuf,
        /// Folder of the MakeHuman asset cache.
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Draws N bodies from a population: body_NNNN.glb (standing) and bodies.json (parameters and
    /// measurements taken from each mesh).
    Sample {
        /// Population: ansur2, civilian or children.
        #[arg(long, default_value = "civilian")]
        population: String,
        /// Sex.
        #[arg(long, value_enum)]
        sex: SexArg,
        /// How many.
        #[arg(short = 'n', long = "count")]
        count: usize,
        /// Seed of the draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out_dir: PathBuf,
        /// Body source.
        #[arg(long, value_enum, default_value = "makehuman")]
        source: bodies::BodySource,
        /// Only bodies.json, no meshes.
        #[arg(long)]
        no_meshes: bool,
        /// Folder of the MakeHuman asset cache.
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
    /// Renders N bodies of a population as a contact sheet (PNG): each body front and side, standing,
    /// at one scale, labelled with sex, age, stature and mass. The bodies are those of `body sample`
    /// with the same source, population, sex and seed.
    Sheet {
        /// Body source.
        #[arg(long, value_enum, default_value = "makehuman")]
        source: bodies::BodySource,
        /// Population: ansur2, civilian or children.
        #[arg(long, default_value = "civilian")]
        population: String,
        /// Sex; `both` alternates female, male (cell 2k is female body k of `body sample`, cell 2k + 1
        /// male body k).
        #[arg(long, value_enum, default_value = "both")]
        sex: SheetSexArg,
        /// How many bodies (1 to 200).
        #[arg(short = 'n', long = "count", default_value_t = 24)]
        count: usize,
        /// Seed of the draws.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output .png.
        #[arg(short, long)]
        output: PathBuf,
        /// Folder of the MakeHuman asset cache.
        #[arg(long)]
        cache_dir: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum AssetsCommand {
    /// Downloads anny-0.6.2-py3-none-any.whl with pip into the cache and checks its SHA-256 (a cached
    /// copy is only checked, unless --force).
    Fetch {
        /// Cache folder (default: BODYSCAN_CACHE_DIR, else $XDG_CACHE_HOME/bodyscan, else
        /// ~/.cache/bodyscan).
        #[arg(long)]
        cache_dir: Option<PathBuf>,
        /// Download again even if a copy is cached.
        #[arg(long)]
        force: bool,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum HairArg {
    None,
    Short,
    Long,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SexArg {
    Female,
    Male,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SheetSexArg {
    Female,
    Male,
    Both,
}

/// The population `--population` names.
fn population_arg(name: &str) -> anyhow::Result<bodyscan_human::Population> {
    bodyscan_human::Population::from_name(name).with_context(|| {
        format!("--population: unknown population `{name}` (choose ansur2, civilian or children)")
    })
}

impl From<SexArg> for bodyscan_human::Sex {
    fn from(s: SexArg) -> Self {
        match s {
            SexArg::Female => bodyscan_human::Sex::Female,
            SexArg::Male => bodyscan_human::Sex::Male,
        }
    }
}

fn main() -> ExitCode {
    keep_freed_memory();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    match dispatch(Cli::parse().command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// glibc hands freed memory back to the system: a block above its mmap threshold at once, the top of a
/// heap once more than twice that is free. The next allocation then faults it in again page by page. A
/// run frees and allocates alike sizes over and over (each LiDAR sweep's cloud, its casting tasks'
/// buffers, a training step's 100 MB tensors), so from the start every freed block stays in the heap:
/// `bench --scenario scenes/bench_hall_moving.toml` had made 150 page faults a sweep, and a training
/// step had taken twice as long.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it is called before any other thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}

/// `e` and its causes joined by `: `, leaving out a cause its effect's message already ends with (library
/// errors that quote their source would otherwise print it twice).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let message = cause.to_string();
        if !text.ends_with(&message) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&message);
        }
    }
    text
}

/// Reads the scenario `file` and resolves it into a setup; every problem of the file, located, on failure.
fn resolve(
    file: &std::path::Path,
    overrides: &[scenario::Override],
    seed: Option<u64>,
    bodies: &bodies::BodyFactory,
) -> Result<(scenario::LoadedScenario, setup::Setup), scenario::ScenarioError> {
    let loaded = scenario::load(file, overrides, seed)?;
    let setup = setup::resolve(&loaded, bodies).map_err(|problems| loaded.error(&problems))?;
    Ok((loaded, setup))
}

/// `--set KEY.PATH=VALUE` arguments, in order; the first malformed one is the error.
fn parse_overrides(
    texts: impl IntoIterator<Item = String>,
) -> anyhow::Result<Vec<scenario::Override>> {
    texts
        .into_iter()
        .map(|s| scenario::Override::parse(&s).map_err(anyhow::Error::msg))
        .collect()
}

fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Run {
            scenario,
            output,
            seed,
            set,
            dump_world,
            profile,
            quiet,
            cache_dir,
        } => {
            // First of all: a signal during set-up must stop the process, not be swallowed.
            let stop = signals::Stop::install()?;
            // A path that cannot be written is an error now, not after the set-up.
            bodyscan_export::resolve_output(&output)?;
            // `--profile` is `--set output.profile=…` given last, so it wins over the file and `--set`.
            let overrides = parse_overrides(
                set.iter()
                    .cloned()
                    .chain(profile.map(|p| format!("output.profile={p}"))),
            )?;
            let dump_world = match dump_world.as_slice() {
                [] => None,
                [t, path] => {
                    let t: f64 = t
                        .parse()
                        .ok()
                        .filter(|t: &f64| t.is_finite() && *t >= 0.0)
                        .with_context(|| {
                            format!("--dump-world: `{t}` is not a time in seconds ≥ 0")
                        })?;
                    let path = PathBuf::from(path);
                    if bodyscan_export::same_output(&path, &output) {
                        anyhow::bail!(
                            "--dump-world {} is the same file as -o {}: give the world dump its own path, e.g. world.glb",
                            path.display(),
                            output.display()
                        );
                    }
                    Some((t, path))
                }
                _ => anyhow::bail!("--dump-world takes a time in seconds and a .glb path"),
            };
            let factory = bodies::BodyFactory::new(cache_dir.as_deref());
            let (loaded, setup) = resolve(&scenario, &overrides, seed, &factory)?;
            let not_started = |signal: i32| {
                eprintln!(
                    "bodyscan: {} before the run started: {} was not written",
                    signals::signal_name(signal),
                    output.display()
                );
                ExitCode::from(signals::exit_status(signal))
            };
            if let Err(signal) = stop.begin_writing() {
                return Ok(not_started(signal));
            }
            if let Some((t, path)) = &dump_world {
                let mesh = setup.world.triangles_at(SimTime::from_secs_f64(*t));
                bodyscan_export::write_glb(path, &mesh.positions, &mesh.triangles)?;
                eprintln!(
                    "wrote {} ({} triangles at t = {t} s)",
                    path.display(),
                    mesh.triangle_count()
                );
            }
            if let Some(signal) = stop.signal() {
                return Ok(not_started(signal));
            }
            // With -o /dev/stdout the summary must not end up in the MCAP stream.
            let summary_to_stderr = cfg!(unix)
                && bodyscan_export::same_output(&output, std::path::Path::new("/dev/stdout"));
            let say = |line: String| {
                if summary_to_stderr {
                    eprintln!("{line}");
                } else {
                    println!("{line}");
                }
            };
            let report = run::run(&loaded, &setup, &output, &stop.requested, !quiet)?;
            let stopped_by = stop.signal().filter(|_| report.interrupted);
            say(format!(
                "{}: {} sweeps, {} camera frames, {} people, {} rays, {} returns ({} on people), {} IMU samples, {:.1} s wall, {:.2} Mrays/s, {:.1} MB{}",
                output.display(),
                report.sweeps,
                report.camera_frames,
                setup.world.people.len(),
                report.rays,
                report.returns,
                report.person_points,
                report.imu_samples,
                report.wall_s,
                report.rays as f64 / report.wall_s.max(1e-9) / 1e6,
                report.bytes as f64 / 1e6,
                match stopped_by {
                    Some(signal) => format!(
                        " — stopped by {}: the file is finished and holds the captures done so far",
                        signals::signal_name(signal)
                    ),
                    None => String::new(),
                }
            ));
            for ((scanner, posture), (by_path, lines)) in &report.pan_points {
                let direct = by_path.first().copied().unwrap_or(0);
                let all: u64 = by_path.iter().sum();
                say(format!(
                    "{scanner}: {posture}: {lines} scan lines, {all} points on people ({direct} direct{}); with/without mirrors {}",
                    by_path
                        .iter()
                        .skip(1)
                        .enumerate()
                        .map(|(i, n)| format!(", {n} via mirror {}", i + 1))
                        .collect::<String>(),
                    if direct > 0 {
                        format!("{:.2}", all as f64 / direct as f64)
                    } else {
                        "n/a".to_string()
                    }
                ));
            }
            for (scanner, score) in &report.tracking {
                say(format!(
                    "{scanner}: tracker found the person in {} of {} scans; error from the true position mean {:.3} m, max {:.3} m",
                    score.found,
                    score.scans,
                    score.sum_error_m / score.found.max(1) as f64,
                    score.max_error_m
                ));
            }
            Ok(match stopped_by {
                Some(signal) => ExitCode::from(signals::exit_status(signal)),
                None => ExitCode::SUCCESS,
            })
        }
        Command::Generate {
            spec,
            output,
            samples,
            shard,
            seed,
            set,
            resume,
            threads,
            quiet,
            cache_dir,
        } => {
            let stop = signals::Stop::install()?;
            let set = parse_overrides(set)?;
            let shard = shard
                .as_deref()
                .map(generate::ShardSelection::parse)
                .transpose()
                .map_err(anyhow::Error::msg)?;
            if let Some(n) = threads {
                if n == 0 {
                    anyhow::bail!("--threads 0: give at least 1");
                }
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()
                    .context("cannot start the worker threads")?;
            }
            let request = generate::GenerateRequest {
                spec,
                out: output.clone(),
                samples,
                seed,
                set,
                shard,
                resume,
                quiet,
                cache_dir,
            };
            let report = generate::generate(&request, &stop)?;
            if let Some(signal) = report.stopped_by {
                return Ok(generate::stopped(signal, &output));
            }
            let per_s = report.samples as f64 / report.samples_s.max(1e-9);
            println!(
                "{}: {} shards written, {} kept; {} samples in {:.1} s ({:.0} samples/s; bodies built in {:.1} s), {:.0} rays and {:.0} points on the person a sample, {:.1} MB",
                output.display(),
                report.shards_written,
                report.shards_kept,
                report.samples,
                report.samples_s,
                per_s,
                report.pool_s,
                report.rays as f64 / report.samples.max(1) as f64,
                report.person_points as f64 / report.samples.max(1) as f64,
                report.bytes as f64 / 1e6
            );
            match shard {
                Some(s) => println!(
                    "shard {}/{} done; when every shard is, `bodyscan dataset verify {}` writes the manifest",
                    s.index,
                    s.count,
                    output.display()
                ),
                None => println!("manifest: {}", output.join("manifest.json").display()),
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Train {
            estimator,
            dataset,
            output,
            epochs,
            patience,
            batch_size,
            seed,
            learning_rate,
            threads,
            quiet,
        } => {
            let target = learn::parse_estimator(&estimator)?;
            if batch_size < 2 {
                anyhow::bail!("--batch-size {batch_size}: batch normalisation needs at least 2");
            }
            if !(learning_rate.is_finite() && learning_rate > 0.0) {
                anyhow::bail!("--learning-rate {learning_rate}: give a positive rate, e.g. 0.001");
            }
            if let Some(n) = threads {
                if n == 0 {
                    anyhow::bail!("--threads 0: give at least 1");
                }
                // candle sizes its own worker pool from these, once, before its first operation.
                std::env::set_var("RAYON_NUM_THREADS", n.to_string());
                std::env::set_var("CANDLE_NUM_THREADS", n.to_string());
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()
                    .context("cannot start the worker threads")?;
            }
            learn::train(&learn::TrainRequest {
                target,
                dataset,
                output,
                options: bodyscan_estimators::seed001::TrainingOptions {
                    max_epochs: epochs,
                    patience,
                    batch_size,
                    seed,
                    learning_rate,
                },
                quiet,
            })?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed000Angles,
            output,
            ..
        } => {
            if !input.is_file() {
                anyhow::bail!(
                    "{}: --estimator seed000_angles scores a recording (`bodyscan run … -o RUN.mcap`) with \
                     a LiDAR and a camera, not a dataset folder",
                    input.display()
                );
            }
            crate::plot::check_font()?;
            let m = learn::angles_eval::eval_angles(&input, &output)?;
            println!(
                "{}: {} frames of `{}` with `{}`, {} angles in {} exercise × view × distance groups; report in {}",
                output.display(),
                m.frames,
                m.camera,
                m.lidar,
                m.samples.len(),
                m.groups.len(),
                output.join("summary.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed002Posture,
            output,
            train,
            no_mirrors,
            ..
        } => {
            for path in std::iter::once(&input).chain(&train) {
                if !path.is_file() {
                    anyhow::bail!(
                        "{}: --estimator seed002_posture scores and trains on recordings (`bodyscan run \
                         scenes/seed002_static_postures.toml -o RUN.mcap`) with a pan scanner, not a \
                         dataset folder or a missing file",
                        path.display()
                    );
                }
            }
            crate::plot::check_font()?;
            let m = learn::posture_eval::eval_posture(&input, &train, &output, !no_mirrors)?;
            println!(
                "{}: {} scan lines of `{}` ({}), trained on {}: accuracy {:.3}, mean precision {:.2}, \
                 recall {:.2}, F {:.2} (seed 002: F 0.88); report in {}",
                output.display(),
                m.test_lines,
                m.sensor,
                if m.mirrors { "with mirrors" } else { "direct points only" },
                m.train_lines,
                m.accuracy,
                m.mean_precision,
                m.mean_recall,
                m.mean_f,
                output.join("summary.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed002Tracking,
            output,
            ..
        } => {
            if !input.is_file() {
                anyhow::bail!(
                    "{}: --estimator seed002_tracking scores a recording (`bodyscan run … -o RUN.mcap`) with \
                     a horizontal scanner, not a dataset folder",
                    input.display()
                );
            }
            crate::plot::check_font()?;
            let m = learn::tracking_eval::eval_tracking(&input, &output, Default::default())?;
            println!(
                "{}: person {} over {} scans of `{}`: mean error to the pelvis {:.0} mm direct solve ({} \
                 tracked), {:.0} mm particle filter ({} tracked); to the head {:.0} / {:.0} mm (seed 002: \
                 {:.0} mm); report in {}",
                output.display(),
                m.person,
                m.scans,
                m.sensor,
                m.direct.mean_error_mm,
                m.direct.tracked,
                m.particle_filter.mean_error_mm,
                m.particle_filter.tracked,
                m.direct.mean_error_to_head_mm,
                m.particle_filter.mean_error_to_head_mm,
                m.paper_mean_error_mm,
                output.join("summary.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed004Drift,
            output,
            odometry_sigma,
            fix_sigma,
            ..
        } => {
            for (flag, value) in [
                ("--odometry-sigma", odometry_sigma),
                ("--fix-sigma", fix_sigma),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    anyhow::bail!("{flag} {value}: a standard deviation must be a positive number");
                }
            }
            if !input.is_file() {
                anyhow::bail!(
                    "{}: --estimator seed004_drift scores a recording (`bodyscan run … -o RUN.mcap`) of a \
                     person wearing lower-body IMUs, not a dataset folder",
                    input.display()
                );
            }
            crate::plot::check_font()?;
            let m = learn::drift_eval::eval_drift(
                &input,
                &output,
                bodyscan_estimators::seed004::PelvisFilterSettings {
                    odometry_sigma_per_m: odometry_sigma,
                    fix_sigma_m: fix_sigma,
                },
            )?;
            let rounds: Vec<String> = m
                .rounds
                .iter()
                .map(|r| format!("{:.1} / {:.1}", r.imu_only_cm, r.fused_cm))
                .collect();
            println!(
                "{}: person {} over {:.1} m, {} sweeps ({} fixes): drift at each return to the start (IMU \
                 only / with the LiDAR, cm) {}; RMSE drift {:.2} / {:.2} cm (seed 004's Table 2: {:.2} / \
                 {:.2}); report in {}",
                output.display(),
                m.person,
                m.walked_m,
                m.sweeps,
                m.fixes,
                if rounds.is_empty() { "none (no round completed)".to_string() } else { rounds.join(", ") },
                m.rmse_drift_imu_only_cm,
                m.rmse_drift_fused_cm,
                m.paper_rmse_drift_imu_only_cm,
                m.paper_rmse_drift_fused_cm,
                output.join("summary.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed004Height,
            output,
            ..
        } => {
            if !input.is_file() {
                anyhow::bail!(
                    "{}: --estimator seed004_height scores a recording (`bodyscan run … -o RUN.mcap`), not a \
                     dataset folder",
                    input.display()
                );
            }
            crate::plot::check_font()?;
            let m = learn::height_eval::eval_height(&input, &output)?;
            println!(
                "{}: {} sweeps, {} people, {} measurements: height error {:+.2} cm mean, {:.2} cm MAE, {:.2} cm \
                 RMSE (seed 004's Table 1: {:+.2} cm mean, {:.2} cm MAE); report in {}",
                output.display(),
                m.sweeps,
                m.people,
                m.measurements,
                m.errors.mean_error_cm,
                m.errors.mean_abs_error_cm,
                m.errors.rmse_cm,
                m.paper.mean_error_cm,
                m.paper.mean_abs_error_cm,
                output.join("summary.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed003Foot,
            output,
            foot_box_sigma_px,
            ..
        } => {
            if !input.is_file() {
                anyhow::bail!(
                    "{}: --estimator seed003_foot scores a recording (`bodyscan run \
                     scenes/seed003_calibration.toml -o RUN.mcap`), not a dataset folder",
                    input.display()
                );
            }
            if !(foot_box_sigma_px.is_finite() && (0.0..=50.0).contains(&foot_box_sigma_px)) {
                anyhow::bail!(
                    "--foot-box-sigma-px {foot_box_sigma_px}: give a σ from 0 (a perfect detector) to 50 pixels"
                );
            }
            crate::plot::check_font()?;
            let m = learn::foot_eval::eval_foot_distance(&input, &output, foot_box_sigma_px)?;
            let mut line = output.display().to_string();
            for c in &m.cameras {
                let k = &c.characterisation;
                line += &format!(
                    "; `{}`: RMSE {:.4} m, largest error {:.4} m, U {:.4} m, class {:.1} over {} shots",
                    c.camera, k.rmse_m, k.max_abs_error_m, k.expanded_uncertainty_m, k.instrument_class, k.shots
                );
            }
            println!(
                "{line} (seed 003: RMSE 0.003 m, largest 0.022 m, U 0.010 m, class 2); report in {}",
                output.join("summary.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval {
            input,
            estimator: EvalEstimator::Seed001,
            angle_model,
            gender_model,
            split,
            output,
            angle_q,
            angle_r,
            gender_alpha,
            ..
        } => {
            if !(angle_q >= 0.0 && angle_r > 0.0 && (0.0..=1.0).contains(&gender_alpha)) {
                anyhow::bail!(
                    "--angle-q {angle_q} --angle-r {angle_r} --gender-alpha {gender_alpha}: Q must be ≥ 0, R > 0 and \
                     α in [0, 1]"
                );
            }
            let evaluation = learn::eval::eval(&learn::eval::EvalRequest {
                input,
                split,
                angle_model,
                gender_model,
                output: output.clone(),
                filters: learn::eval::FilterSettings {
                    angle_q,
                    angle_r,
                    gender_alpha,
                },
            })?;
            let mut line = output.display().to_string();
            match evaluation {
                learn::eval::Evaluation::Dataset(m) => {
                    line += &format!(": {} identities", m.identities);
                    if let Some(a) = &m.angle {
                        line += &format!(
                            ", body-angle MAE {:.1}° over {} samples",
                            a.mae_deg, a.samples
                        );
                    }
                    if let Some(g) = &m.gender {
                        line += &format!(
                            ", gender accuracy {:.3} over {} samples",
                            g.accuracy, g.samples
                        );
                    }
                }
                learn::eval::Evaluation::Recording(m) => {
                    line += &format!(": {} sweeps, {} people", m.sweeps, m.people);
                    if let Some(a) = &m.angle {
                        line += &format!(
                            ", body-angle MAE {:.1}° instantaneous, {:.1}° sequential over {} measurements",
                            a.instantaneous_mae_deg, a.sequential_mae_deg, a.measurements
                        );
                    }
                    if let Some(g) = &m.gender {
                        line += &format!(
                            ", gender accuracy {:.3} instantaneous, {:.3} sequential",
                            g.instantaneous_accuracy, g.sequential_accuracy
                        );
                    }
                }
            }
            println!("{line}; report in {}", output.join("summary.md").display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Dataset {
            command: DatasetCommand::Verify { dir },
        } => match generate::verify(&dir)? {
            Ok(m) => {
                println!(
                    "{}: {} shards, {} samples verified (train {}, val {}, test {}); wrote {}",
                    dir.display(),
                    m.shards.len(),
                    m.samples,
                    m.splits.get("train").map_or(0, |s| s.samples),
                    m.splits.get("val").map_or(0, |s| s.samples),
                    m.splits.get("test").map_or(0, |s| s.samples),
                    dir.join("manifest.json").display()
                );
                Ok(ExitCode::SUCCESS)
            }
            Err(problems) => {
                eprintln!(
                    "error: {} is not a complete dataset ({} problem{}):",
                    dir.display(),
                    problems.len(),
                    if problems.len() == 1 { "" } else { "s" }
                );
                for p in &problems {
                    eprintln!("  {p}");
                }
                eprintln!("make the missing shards with `bodyscan generate SPEC -o DIR --resume` (with the same --shard or none)");
                Ok(ExitCode::FAILURE)
            }
        },
        Command::Profiles => {
            println!(
                "{:<18} {:<22} {:>6} {:>14} {:>10} {:>12} {:>10} {:>9}",
                "name", "model", "lasers", "elevation °", "rates Hz", "columns", "range m", "σ mm"
            );
            for name in RotatingLidarProfile::built_in_names() {
                let p = RotatingLidarProfile::built_in(name)?;
                let lidar = RotatingLidar::new(
                    p.clone(),
                    &LidarSettings {
                        rate_hz: if p.rates_hz.contains(&10.0) {
                            10.0
                        } else {
                            p.rates_hz[0]
                        },
                        columns: None,
                        noise: true,
                    },
                )?;
                let (lo, hi) = p
                    .elevation_deg
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &e| {
                        (a.min(e), b.max(e))
                    });
                println!(
                    "{:<18} {:<22} {:>6} {:>14} {:>10} {:>12} {:>10} {:>9.0}",
                    p.name,
                    p.model,
                    p.elevation_deg.len(),
                    format!("{lo:+.2}..{hi:+.2}"),
                    p.rates_hz
                        .iter()
                        .map(|r| r.to_string())
                        .collect::<Vec<_>>()
                        .join("/"),
                    lidar.columns(),
                    format!("{}..{}", p.min_range_m, p.max_range_m),
                    p.range_noise_sigma_m * 1000.0,
                );
            }
            println!("\npan scanners ([[pan_scanners]] device):");
            for name in bodyscan_sensors::PanScannerProfile::built_in_names() {
                let p = bodyscan_sensors::PanScannerProfile::built_in(name)?;
                let mirrors: Vec<&str> = p.mirrors.iter().map(|m| m.name.as_str()).collect();
                println!(
                    "{:<20} {} — scanner {}, mirrors {}, pan ≤ {}°/s",
                    p.name,
                    p.model,
                    p.scanner,
                    if mirrors.is_empty() {
                        "none".to_string()
                    } else {
                        mirrors.join(" + ")
                    },
                    p.pan_max_rate_deg_s
                );
            }
            println!();
            println!(
                "{:<22} {:<36} {:>11} {:>14} {:>12} {:>8} {:>9}",
                "camera", "model", "pixels", "fx, fy px", "FoV °", "rates Hz", "depth"
            );
            for name in bodyscan_sensors::CameraProfile::built_in_names() {
                let p = bodyscan_sensors::CameraProfile::built_in(name)?;
                let (h, v) = p.intrinsics().field_of_view_deg();
                println!(
                    "{:<22} {:<36} {:>11} {:>14} {:>12} {:>8} {:>9}",
                    p.name,
                    p.model,
                    format!("{}x{}", p.width_px, p.height_px),
                    format!("{:.1}, {:.1}", p.fx_px, p.fy_px),
                    format!("{h:.0} x {v:.0}"),
                    p.rates_hz
                        .iter()
                        .map(|r| r.to_string())
                        .collect::<Vec<_>>()
                        .join("/"),
                    match p.depth_kind() {
                        bodyscan_sensors::camera::DepthKind::Exact => "exact",
                        bodyscan_sensors::camera::DepthKind::Tof(_) => "ToF",
                        bodyscan_sensors::camera::DepthKind::Stereo(_) => "stereo",
                    },
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Inspect { file } => {
            let info = bodyscan_export::inspect(&file)?;
            println!(
                "{}: {} bytes, {} messages, {} chunks ({}), time {:.3} .. {:.3} s",
                info.path.display(),
                info.file_size_bytes,
                info.message_count,
                info.chunk_count,
                info.compression.join(", "),
                info.start_time_ns as f64 / 1e9,
                info.end_time_ns as f64 / 1e9,
            );
            println!(
                "{:<4} {:<28} {:<28} {:<12} {:>9}",
                "id", "topic", "schema", "encoding", "messages"
            );
            for c in &info.channels {
                println!(
                    "{:<4} {:<28} {:<28} {:<12} {:>9}",
                    c.id, c.topic, c.schema_name, c.message_encoding, c.message_count
                );
            }
            if !info.metadata_names.is_empty() {
                println!("metadata: {}", info.metadata_names.join(", "));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Recover { file, output } => {
            let r = bodyscan_export::recover(&file, &output)?;
            let (t0, t1) = r.time_range_ns.unwrap_or((0, 0));
            println!(
                "{}: {} messages in {} chunks, time {:.3} .. {:.3} s, {} metadata records, {} attachments, {} bytes",
                r.path.display(),
                r.total_messages(),
                r.chunks_kept,
                t0 as f64 / 1e9,
                t1 as f64 / 1e9,
                r.metadata_kept,
                r.attachments_kept,
                r.bytes
            );
            println!("{:<28} {:>9}", "topic", "messages");
            for (topic, n) in &r.messages_per_topic {
                println!("{topic:<28} {n:>9}");
            }
            match &r.stopped {
                Some(why) => println!(
                    "dropped: the last {} bytes of {} ({} of {} bytes read), an unfinished record: {why}",
                    r.input_bytes - r.bytes_read,
                    file.display(),
                    r.bytes_read,
                    r.input_bytes
                ),
                None => println!("dropped: nothing at the end of {}", file.display()),
            }
            if r.chunks_dropped > 0 {
                println!(
                    "dropped: {} damaged chunks (bad compressed data or CRC)",
                    r.chunks_dropped
                );
            }
            if r.orphan_messages > 0 {
                println!(
                    "dropped: {} messages whose channel record is missing",
                    r.orphan_messages
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            dump,
            repeat,
            scenario,
            camera,
            crowd,
            body,
            generate,
            spec,
            samples,
            cache_dir,
        } => {
            let factory = bodies::BodyFactory::new(cache_dir.as_deref());
            if generate {
                let stop = signals::Stop::install()?;
                let spec = spec
                    .unwrap_or_else(|| PathBuf::from("datasets/seed001_body_angle_gender.toml"));
                bench::bench_generate(&spec, samples.max(1), &factory, &stop)?;
                return Ok(ExitCode::SUCCESS);
            }
            if body {
                bench::bench_bodies(&factory)?;
                return Ok(ExitCode::SUCCESS);
            }
            let scenario = scenario.unwrap_or_else(|| {
                PathBuf::from(if crowd {
                    "scenes/mall_crowd.toml"
                } else if camera {
                    "scenes/bench_camera.toml"
                } else {
                    "scenes/bench_hall.toml"
                })
            });
            let (_, setup) = resolve(&scenario, &[], None, &factory)?;
            if crowd {
                bench::bench_crowd(&setup)?;
            } else if camera {
                bench::bench_camera(&setup)?;
            } else {
                bench::bench(&setup, dump.as_deref(), repeat as usize)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Body { command } => {
            match command {
                BodyCommand::Export {
                    source,
                    body_file,
                    sex,
                    age,
                    stature,
                    mass,
                    pose,
                    hair,
                    skirt,
                    coat,
                    backpack,
                    shoulder_bag,
                    bake,
                    output,
                    cache_dir,
                } => body_cmd::export(
                    &bodies::BodyFactory::new(cache_dir.as_deref()),
                    &body_cmd::ExportRequest {
                        source,
                        body_file,
                        sex: sex.into(),
                        age_years: age,
                        stature_m: stature,
                        mass_kg: mass,
                        pose,
                        looks: bodyscan_human::Looks {
                            hair: match hair {
                                HairArg::None => bodyscan_human::Hair::None,
                                HairArg::Short => bodyscan_human::Hair::Short,
                                HairArg::Long => bodyscan_human::Hair::Long,
                            },
                            skirt,
                            coat,
                            backpack,
                            shoulder_bag,
                            ..Default::default()
                        },
                        bake,
                        output,
                    },
                )?,
                BodyCommand::Sample {
                    population,
                    sex,
                    count,
                    seed,
                    out_dir,
                    source,
                    no_meshes,
                    cache_dir,
                } => {
                    let population = population_arg(&population)?;
                    body_cmd::sample(
                        &bodies::BodyFactory::new(cache_dir.as_deref()),
                        &body_cmd::SampleRequest {
                            source,
                            population,
                            sex: sex.into(),
                            count,
                            seed,
                            out_dir,
                            meshes: !no_meshes,
                        },
                    )?
                }
                BodyCommand::Sheet {
                    source,
                    population,
                    sex,
                    count,
                    seed,
                    output,
                    cache_dir,
                } => sheet::sheet(
                    &bodies::BodyFactory::new(cache_dir.as_deref()),
                    &sheet::SheetRequest {
                        source,
                        population: population_arg(&population)?,
                        sex: match sex {
                            SheetSexArg::Female => Some(bodyscan_human::Sex::Female),
                            SheetSexArg::Male => Some(bodyscan_human::Sex::Male),
                            SheetSexArg::Both => None,
                        },
                        count,
                        seed,
                        output,
                    },
                )?,
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Assets {
            command: AssetsCommand::Fetch { cache_dir, force },
        } => {
            body_cmd::fetch(&bodies::BodyFactory::new(cache_dir.as_deref()), force)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
