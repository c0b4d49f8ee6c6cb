// tee-cli: the headless front end of the TEE trainer core (simulate, plan, cohort, bench).

#include "cli_goals.h"
#include "cli_report.h"
#include "training/expert_path.h"
#include "video/navigation_video.h"
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "cli_args.h"
#include "common/atomic_file.h"
#include "common/digest.h"
#include "common/error.h"
#include "common/json_diff.h"
#include "common/json_util.h"
#include "common/resources.h"
#include "common/rng.h"
#include "env/vector_env.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "probe/kinematics.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/trainer.h"
#include "usim/benchmark.h"
#include "usim/image_io.h"
#include "usim/simulator.h"
#include "views/view_planner.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <csignal>
#include <sstream>

#include <unistd.h>
#include <fstream>

namespace fs = std::filesystem;
using namespace teesim;

namespace {

// libgomp's worker threads spin between parallel regions by default (its wait policy, read
// once when the library loads). On a small machine shared with other busy processes the
// spinning takes the cores those processes need and slows everyone: beside a two-job build and
// a training run, a learner update took 456-577 ms spinning and 175-196 ms sleeping (README).
// So the commands that run libtorch start themselves again with OMP_WAIT_POLICY=PASSIVE
// unless the user chose a policy; kOmpDefaultMarker tells the new process it was tee-cli's choice.
constexpr const char* kOmpDefaultMarker = "TEE_OMP_WAIT_POLICY_DEFAULT";

void execWithPassiveOmpWait(char** argv, const std::string& command) {
    static const char* kTorchCommands[] = {"train", "eval", "calibrate", "bench"};
    if (std::getenv("OMP_WAIT_POLICY")) return;
    if (std::find(std::begin(kTorchCommands), std::end(kTorchCommands), command) == std::end(kTorchCommands)) return;
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    ::setenv(kOmpDefaultMarker, "1", 1);
    ::execv("/proc/self/exe", argv);
    // Still here: the libraries keep their default; say so and go on.
    std::fprintf(stderr, "warning: could not restart with OMP_WAIT_POLICY=PASSIVE (%s); OpenMP threads spin while idle\n",
                 std::strerror(errno));
    ::unsetenv("OMP_WAIT_POLICY");
    ::unsetenv(kOmpDefaultMarker);
}

// The OpenMP wait policy this process runs with, for the commands' first lines.
std::string ompWaitPolicyDescription() {
    const char* policy = std::getenv("OMP_WAIT_POLICY");
    if (!policy) return "OpenMP wait policy: library default (spinning)";
    return std::string("OpenMP wait policy: ") + policy +
           (std::getenv(kOmpDefaultMarker) ? " (tee-cli's default; set OMP_WAIT_POLICY to choose)" : " (OMP_WAIT_POLICY)");
}

const char* kMainUsage =
    "usage: tee-cli <command> [options]\n"
    "\n"
    "commands:\n"
    "  simulate   render a B-mode image, its label image and the pose JSON\n"
    "  plan       the standard-view table of a patient\n"
    "  cohort     list patients and splits; export a patient's label map to NIfTI\n"
    "  train      train a CRL policy (crl-d, crl-b, crl-ba) or a per-view baseline (sac, rl-tee) headless\n"
    "  eval       the seed paper's evaluation protocol on the test split\n"
    "  average    average the weights of checkpoints of one run into a model\n"
    "  bench      simulation and learner speed figures\n"
    "  navigate   an autopilot run from one view to another, optionally as a video\n"
    "  calibrate  calibrate a policy's goal-confidence meter on the validation split\n"
    "  goals      a goals file of bookmarks at held-out views on a split's patients (eval --goals custom)\n"
    "  report     a trainee's instructor report (PDF) from the trainer's progress database\n"
    "\n"
    "Run 'tee-cli <command> --help' for the options of a command.\n";

const char* kPatientOptions =
    "  --cohort NAME       default (929 patients) or laa (26, LAA labelled) [default]\n"
    "  --patient ID        a cohort patient, e.g. P001 [the cohort's first test patient]\n"
    "  --nifti PATHS       instead of a cohort patient: this project's label map (.nii/.nii.gz), or\n"
    "                      TotalSegmentator mask folders (comma-separated: the 'total' and\n"
    "                      'heartchambers_highres' tasks' output folders), or multilabel maps with --labels\n"
    "  --labels MAP        class map of a multilabel --nifti file: total, heartchambers_highres or a\n"
    "                      JSON file {\"1\": \"heart\", ...} (one, or one per file, comma-separated)\n"
    "  --ct PATH           the CT the labels were segmented from (.nii/.nii.gz, or its DICOM series folder): the echo model\n"
    "                      modulates each tissue's scattering by its HU (calcium bright, with a shadow)\n"
    "  --voxel-mm X        voxel size masks and multilabel maps are resampled to [1.5]\n";

const char* kSimulateUsage =
    "usage: tee-cli simulate [patient options] (--view ID | --all-views | --state A,R,O,F,L) [options]\n"
    "\n"
    "Renders the simulated TEE image at a standard view or an explicit probe state and writes\n"
    "<prefix>_bmode.png, <prefix>_labels.png (pixel = label ID), <prefix>_overlay.png and <prefix>.json.\n"
    "\n"
    "patient options:\n%s"
    "options:\n"
    "  --view ID           a view of the library (tee-cli plan lists them): me_4ch, me_2ch, tg_mid_sax,\n"
    "                      ue_aortic_arch_lax, ... (or its name: 'ME 4CH', 'TG Mid SAX', ...)\n"
    "  --all-views         every standard view, plus a montage (views.png)\n"
    "  --state A,R,O,F,L   advance mm, rotation deg, omniplane deg, anteflex deg, lateral flex deg\n"
    "  --size WxH          output size, 64..512 each [256x256]\n"
    "  --seed N            noise seed [0]\n"
    "  --out DIR           output folder [out/simulate]\n"
    "  --prefix NAME       file-name prefix [the view id, or 'state']\n";

const char* kPlanUsage =
    "usage: tee-cli plan [patient options] [--json PATH]\n"
    "\n"
    "Finds each standard view's probe state and prints state, residual and visible structures.\n"
    "\n"
    "patient options:\n%s"
    "options:\n"
    "  --json PATH         also write the table as JSON\n";

const char* kCohortUsage =
    "usage: tee-cli cohort list [--cohort NAME] [--split train|val|test]\n"
    "       tee-cli cohort info [--cohort NAME] [--patient ID | --nifti PATHS [--labels MAP] [--ct PATH]]\n"
    "       tee-cli cohort export [--cohort NAME] [--patient ID] --out PATH.nii.gz [--ct-out CT.nii.gz]\n"
    "       tee-cli cohort export [--cohort NAME] [--patient ID] --format totalsegmentator --out DIR [--no-extras] [--ct-out CT.nii.gz]\n"
    "\n"
    "list prints patient IDs with their split; info prints a patient's structure volumes and\n"
    "generation cost, and for --nifti where each structure came from (file, label or derived);\n"
    "export writes the label map as NIfTI plus a landmark sidecar JSON, or with --format\n"
    "totalsegmentator the masks TotalSegmentator would write for it (DIR/total/,\n"
    "DIR/heartchambers_highres/ and, unless --no-extras, DIR/tee_extras/ with the structures\n"
    "TotalSegmentator does not segment); --ct-out also writes a synthetic CT (tissue-typical HU\n"
    "plus noise) on the same grid and orientation.\n";

const char* kTrainUsage =
    "usage: tee-cli train --out DIR [options]\n"
    "       tee-cli train --resume DIR [--refill-replay] [--snapshot-every N] [--snapshot-from STEPS]\n"
    "                     [--lr-decay-from STEPS [--lr-final X]]\n"
    "\n"
    "Trains a goal-conditioned Contrastive RL policy, or a per-view baseline (--preset sac or rl-tee\n"
    "with --view: one model per view, started around that view and rewarded for moving towards it).\n"
    "Writes DIR/config.json, DIR/metrics.jsonl,\n"
    "DIR/learning_curve.png, DIR/checkpoint.teemodel + DIR/replay-<steps>.bin (atomic, at episode\n"
    "boundaries; the run ends on one) and DIR/model.teemodel (the policy alone, ~4 MB). Ctrl-C\n"
    "stops (the checkpoint stays at the last boundary); --resume continues exactly. A run folder\n"
    "moved to another machine without its replay-<steps>.bin (config.json, checkpoint.teemodel and\n"
    "metrics.jsonl suffice) resumes with --refill-replay: the replay is collected again with the\n"
    "checkpoint's policy before learning goes on (no longer bit-identical from there; the model\n"
    "records the step).\n"
    "\n"
    "options:\n"
    "  --preset NAME       crl-d, crl-b, crl-ba, sac or rl-tee [crl-ba]\n"
    "  --view NAME         the view a per-view baseline learns: me_4ch, me_2ch, me_lax or me_av_sax\n"
    "  --cohort NAME       default or laa [default]\n"
    "  --start-views LIST  comma-separated views episodes start (and goals lie) around; never me_5ch\n"
    "                      [me_4ch,me_2ch,me_lax,me_av_sax; plus me_laa for --cohort laa]\n"
    "  --split NAME        train, val or test [train]\n"
    "  --patients N        use the first N patients of the split [all]\n"
    "  --patient-window N  patients active at a time, rotating through all of them: one in, one out\n"
    "                      every --rotate-every steps (bounds memory: ~73 MB per built patient) [all]\n"
    "  --rotate-every N    environment steps between patient rotations [2000]\n"
    "  --steps N           environment steps [100000]\n"
    "  --envs N            parallel environments [8]\n"
    "  --threads N         environment worker threads [2]\n"
    "  --batch N           batch size (rows of the contrastive matrix) [256]\n"
    "  --gamma X           discount; CRL's positive goals lie Geom(1 - gamma) steps ahead [0.99]\n"
    "  --episode-length N  steps per episode [50]\n"
    "  --cross-goals X     share of episodes whose goal is another start view of the patient [0]\n"
    "  --random-goals X    share of episodes whose goal is a random reachable pose (never near ME 5CH) [0]\n"
    "  --random-starts X   share of episodes that start at a random reachable pose [0]\n"
    "  --extra-start-views LIST more views episodes start around (stations beyond the start views;\n"
    "                      never me_5ch), drawn for --extra-start-share of the view-started episodes;\n"
    "                      view-to-view and random goals range over both lists\n"
    "  --extra-start-share X share of the view-started episodes that start around an extra view [0]\n"
    "  --extra-start-ramp S a near-to-far curriculum: that share grows linearly from 0 over the first\n"
    "                      S steps [0: the whole share from the start]\n"
    "  --twin-goals X      share of CRL training rows whose positive goal is seen in another of the\n"
    "                      active patients, at the same offset from the same library view (for goal\n"
    "                      images of another patient, as Template goals are; renders each step twice) [0]\n"
    "  --updates-per-step X learner updates per environment step [0.125]\n"
    "  --learning-starts N random-action steps before learning [2000]\n"
    "  --replay N          replay capacity in steps [50000]\n"
    "  --log-every N       progress / metrics interval in steps [2000]\n"
    "  --checkpoint-every N checkpoint interval in steps [20000]\n"
    "  --device NAME       cpu or cuda [cpu]\n"
    "  --seed N            run seed [1]\n"
    "  --init MODEL        start from a model's weights (fine-tuning)\n"
    "  --learner-threads N libtorch threads of the learner [2]\n"
    "  --snapshot-every N  also keep the policy every N steps (at the next episode boundary) as\n"
    "                      DIR/snapshots/model-<steps>.teemodel, for `tee-cli average` [0: none]\n"
    "  --snapshot-from S   the first snapshot at or after step S [0]. Both may be given with\n"
    "                      --resume (they change nothing in the training)\n"
    "  --lr-decay-from S   from step S the critic's and actor's learning rates fall linearly to\n"
    "                      --lr-final times their value at --steps [0: constant rates]\n"
    "  --lr-final X        the rates' final fraction, in (0, 1] [0.1]. Both may be given with\n"
    "                      --resume while neither the run's decay nor the new one has started;\n"
    "                      other options given with --resume must equal the run's settings\n"
    "\n"
    "data-parallel training (c10d, Gloo): start one process per rank, same options on each\n"
    "  --world-size N      ranks in the run [1; else WORLD_SIZE]\n"
    "  --rank R            this process, 0..N-1; rank 0 is the master and writes the run's files [RANK]\n"
    "  --master HOST:PORT  rank 0's address [MASTER_ADDR:MASTER_PORT, else 127.0.0.1:29500]\n"
    "  --master-port-file FILE rank 0 writes the port it listens on to FILE; with --master HOST:0 it\n"
    "                      listens on a port the system picks and the others read it there\n"
    "  --dist-timeout S    rendezvous and collective timeout; a rank that dies or never joins\n"
    "                      stops the others within it, naming the rank [300]\n"
    "  --steps counts the run's steps over all ranks; rank r trains on patients r, r+N, ...\n";

const char* kEvalUsage =
    "usage: tee-cli eval [--model FILES] [--baselines FILES] --out DIR [options]\n"
    "\n"
    "Runs the evaluation protocol: for each test patient and goal, N episodes from random starts;\n"
    "prints mean +- std of the final angle and position errors as Markdown tables for the model\n"
    "and two trivial policies (stay still, uniformly random) on the same episodes; writes\n"
    "DIR/results.md, DIR/episodes.csv and error-distribution plots DIR/errors_<goals>_*.png.\n"
    "For a calibrated model (tee-cli calibrate) it also tables what the trainer's goal-confidence\n"
    "meter showed at each episode's first and last step (far, closer, at the goal, or unsure where the\n"
    "model's unsure rule reads no forecast; the trainer's forecast check is in the --as-trainer rows), and\n"
    "how often it said \"at the goal\" where the episode missed, or ended far (more than 15 mm or 30 deg\n"
    "off; episodes.csv: start_meter, end_meter).\n"
    "Every finished chunk of 32 episodes goes to DIR/journal.jsonl as it ends: --resume continues\n"
    "a stopped evaluation from there (the same command again, with --resume) and ends with the\n"
    "results of one that never stopped.\n"
    "\n"
    "options:\n"
    "  --resume            continue the evaluation whose journal is in DIR (none there: start it);\n"
    "                      refused, naming what differs, when its options (but --threads), the model\n"
    "                      files or the patients differ\n"
    "  --model FILES       comma-separated goal-conditioned model files (tee-cli train writes\n"
    "                      DIR/model.teemodel), one row each (named by file when more than one);\n"
    "                      without it (and without --baselines) only the trivial policies\n"
    "  --search            also evaluate the model with critic-guided action selection (best critic score\n"
    "                      among holding still and single-DOF moves of +-1/4, +-1/2, +-1 steps)\n"
    "  --guidance LIST     the model's rows, comma-separated: actor, search, hybrid (the critic search\n"
    "                      where the calibrated goal score says \"at the goal\", the actor elsewhere;\n"
    "                      needs a calibrated model) [actor; actor,search with --search]\n"
    "  --as-trainer        also two rows per guidance: \"... as the trainer\", the guidance as the trainer\n"
    "                      shows it (observations rendered as the window renders them, the trainer's\n"
    "                      gating: no move while the policy is unsure, hold still at the goal), the\n"
    "                      episode ending where the probe first reaches the goal, as the trainer's\n"
    "                      autopilot stops there; and \"... stopping at the goal\", the same policy\n"
    "                      ungated with that stop, so the two rows' difference is what the gating costs\n"
    "  --baselines FILES   comma-separated per-view baseline models (sac, rl-tee; one per view); each\n"
    "                      kind becomes a row, evaluated on the goals of the views it has models for\n"
    "  --cohort NAME       default or laa [default]\n"
    "  --split NAME        [test]\n"
    "  --patients N        the first N patients of the split [all]\n"
    "  --runs N            episodes per patient and goal [10]\n"
    "  --goals LIST        comma-separated: patient, 5ch, template, laa, cross, custom\n"
    "                      [patient,5ch,template; laa for --cohort laa]\n"
    "                      cross: view to view, from near one view (+-2 mm / +-3 deg) to another view of\n"
    "                      the same patient, every ordered pair, ME 5CH as a goal only; a table per pair\n"
    "  --cross-views LIST  the views cross goals pair up [the model's training start views, else\n"
    "                      me_4ch,me_2ch,me_lax,me_av_sax]\n"
    "  --cross-steps N     steps per cross episode [64]\n"
    "  --goal-file PATH    the goals for --goals custom: a goals file of the trainer's \"Save as goal\"\n"
    "                      (~/.local/share/tee-trainer/goals/goals.json); goals with a pose, each on its\n"
    "                      own patient, episodes from starts around it; image-only goals are listed, not run;\n"
    "                      bookmarks at library views (tee-cli goals) are tabled per view, the goal's name\n"
    "                      in episodes.csv's start_view\n"
    "  --episode-length N  steps per episode [the model's training episode length, else 50]\n"
    "  --threads N         episodes in parallel [2]\n"
    "  --seed N            [2024]\n";

const char* kAverageUsage =
    "usage: tee-cli average --out MODEL [--described-by MODEL] INPUT...\n"
    "\n"
    "Writes the element-wise mean of the weights of the INPUT model or checkpoint files (one agent\n"
    "kind and config, e.g. checkpoints taken late in one training run: stochastic weight averaging)\n"
    "as a model file. Its header records the inputs and their environment steps. Refuses inputs\n"
    "whose config, view or action scale differ. --described-by: a model of the same run (its\n"
    "DIR/model.teemodel) that supplies the run's description (action scale, episode length, ...)\n"
    "to checkpoints written before checkpoints recorded it.\n";

const char* kBenchUsage =
    "usage: tee-cli bench [--cohort NAME] [--patient ID] [--seconds S] [--polar-grid matched|fixed128] [--learner [--preset NAME] [--encoder E] [--threads N] [--profile [--updates N]] [--reference]] [--env] [--train [--patients N] [--updates-per-step X]]\n"
    "\n"
    "Measures single-thread simulation speed at 128x128 and 512x512 over the standard views,\n"
    "and the patient's generation time and size; --polar-grid fixed128 renders on the earlier\n"
    "releases' fixed grid (at least 128 lines x 128 samples) for a comparison on the same machine.\n"
    "Every mode prints the OpenMP wait policy it runs with. --learner measures CRL learner updates per\n"
    "second instead (batch 256, the given preset, N torch threads), with the FLOPs of one update,\n"
    "the GFLOP/s achieved and this machine's GEMM peak on the encoder's largest product (the\n"
    "roofline); --profile prints a per-op table of where an update's time goes; --reference\n"
    "also times the previous implementation of the critic pass first. --env measures\n"
    "environment steps per second on one and on two threads. --train runs real training for\n"
    "--seconds [120] (crl-ba, 8 environments, 0.1 updates per step) and prints the environment\n"
    "steps and updates per second of its learning phase.\n";

const char* kNavigateUsage =
    "usage: tee-cli navigate [patient options] --view START --goal GOAL [--model PATH | --exact-hint] [options]\n"
    "\n"
    "The autopilot from one view of the patient to another view's image, as the trainer runs it:\n"
    "the guidance policy's default guidance (the one `tee-cli calibrate` chose for it, else the critic\n"
    "search), its actor, critic search or hybrid when asked, or the exact hint, one move per step until the\n"
    "goal is reached (within 5 mm and 10 degrees) or the step limit.\n"
    "\n"
    "%s"
    "  --view ID           the start view\n"
    "  --goal ID           the goal view (its image is the goal)\n"
    "  --model PATH        the guidance policy [the shipped models/crl-ba.teemodel]\n"
    "  --actor             follow the policy's 5-DOF action (actor)\n"
    "  --search            follow the critic's best single-DOF move (critic search)\n"
    "  --hybrid            the critic search where the calibrated goal score says \"at the goal\",\n"
    "                      the actor elsewhere (needs a calibrated model)\n"
    "  --exact-hint        follow the exact hint (knows the goal pose; no model)\n"
    "  --steps N           step limit [64]\n"
    "  --video PATH        write the run as a video: .mp4 (or .png, an animated PNG; used when MP4 is\n"
    "                      not available): live image, goal image and 3D view side by side\n"
    "  --fps X             frames per second of the video [8]\n";

const char* kCalibrateUsage =
    "usage: tee-cli calibrate --model PATH [--out PATH] [options]\n"
    "\n"
    "Calibrates the trainer's goal-confidence meter for a guidance policy: on the validation\n"
    "split, observations from each view's own pose to three times the training perturbation away\n"
    "are scored by the critic (its best score over the critic search's moves); the thresholds\n"
    "that best separate 'at the goal' (within 5 mm and 10 degrees), 'closer' (within 15 mm and\n"
    "30 degrees) and 'far' are written into the model file (atomically), with the confusion table\n"
    "printed. The observations include the trainer's starts: each goal seen from other views of the\n"
    "library, slightly perturbed.\n"
    "\n"
    "It also chooses the guidance the trainer and navigate use by default: on the same patients,\n"
    "--guidance-runs episodes per Patient goal and per ordered pair of the model's start views\n"
    "(view to view) with the actor, the critic search and their hybrid (the search where the new\n"
    "calibration says \"at the goal\", the actor elsewhere); the one that reaches the most goals\n"
    "(a tie: the lower angle error) is recorded beside the calibration. On the actor's view-to-view\n"
    "starts it fits the trainer's \"unsure\" rule for image-only goals: of the policy's signals there\n"
    "(the critic's scores of the best move, of holding still and of the actor's move; the end of the\n"
    "forecast of its guidance: score, image against the goal, settling), the one and its threshold\n"
    "that call at most 5 % of the starts the actor goes on to reach (at some step) unsure and the most\n"
    "of those it misses; and it measures the check goals with a pose get (the forecast does not reach\n"
    "the goal). Both are recorded with their figures. With --guidance-runs 0 the recorded rule is kept.\n"
    "\n"
    "options:\n"
    "  --model PATH        the policy (crl-d, crl-b, crl-ba)\n"
    "  --out PATH          where to write the calibrated model [the model itself]\n"
    "  --cohort NAME       default or laa [default]\n"
    "  --split NAME        train, val or test [val]\n"
    "  --patients N        the first N patients of the split (0: all) [24]\n"
    "  --samples N         observations per patient and view [16]\n"
    "  --guidance-runs N   episodes per patient and goal for the choice of the default guidance;\n"
    "                      0 keeps the model's recorded choice [1]\n"
    "  --starts-csv PATH   also write the view-to-view starts the unsure rule is fitted on (one row\n"
    "                      each: the critic's scores, the forecast's, whether the actor reached)\n"
    "  --threads N         episodes in parallel [2]\n"
    "  --seed N            [7]\n";

std::string withPatientOptions(const char* usage) {
    char buf[4096];
    std::snprintf(buf, sizeof buf, usage, kPatientOptions);
    return buf;
}

struct LoadedPatient {
    anatomy::PatientPtr patient;
    std::string source;
    anatomy::ImportedSegmentation imported;  // for --nifti: where each structure came from (volume moved out)
};

// The options every command that loads a patient takes.
const std::initializer_list<const char*> kPatientOptionNames = {"cohort", "patient", "nifti", "labels", "ct", "voxel-mm"};

std::set<std::string> withPatientOptionNames(std::set<std::string> names) {
    for (const char* n : kPatientOptionNames) names.insert(n);
    return names;
}

LoadedPatient loadPatient(const app::Args& args) {
    if (args.has("ct") && !args.has("nifti")) {
        anatomy::ImportOptions o;
        o.ctPath = args.get("ct");
        anatomy::importSegmentation(o);  // refuses with the commands that segment the CT
    }
    if (args.has("nifti")) {
        if (args.has("patient")) throw UsageError("give either --patient or --nifti, not both");
        anatomy::ImportOptions o;
        o.paths = args.getList("nifti");
        if (o.paths.empty()) throw UsageError("--nifti needs a path");
        o.labels = args.get("labels");
        o.ctPath = args.get("ct");
        o.voxelMm = args.getDouble("voxel-mm", anatomy::kImportVoxelMm);
        if (!(o.voxelMm >= 0.5 && o.voxelMm <= 4.0)) throw UsageError("--voxel-mm must be in [0.5, 4]");
        anatomy::ImportedSegmentation s = anatomy::importSegmentation(o);
        for (const auto& w : s.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
        const std::string id = fs::path(o.paths.front()).filename().string();
        LoadedPatient lp;
        lp.source = args.get("nifti") + " (" + s.format + ")";
        lp.patient = anatomy::Patient::fromLabelVolume(id, std::move(s.volume), s.landmarks, {}, std::move(s.huVoxels));
        lp.imported = std::move(s);
        return lp;
    }
    if (args.has("labels")) throw UsageError("--labels needs --nifti (the multilabel file it describes)");
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    const std::string id = args.get("patient", cohort->defaultPatientId());
    return {cohort->patient(id), "cohort " + cohort->config().name, {}};
}

probe::ProbeState parseState(const std::string& text) {
    std::array<double, probe::ProbeState::kDof> a{};
    std::stringstream ss(text);
    std::string item;
    int n = 0;
    while (std::getline(ss, item, ',')) {
        if (n >= probe::ProbeState::kDof) throw UsageError("--state takes 5 comma-separated numbers");
        char* end = nullptr;
        a[n] = std::strtod(item.c_str(), &end);
        if (end == item.c_str() || *end != '\0') throw UsageError("--state: '" + item + "' is not a number");
        ++n;
    }
    if (n != probe::ProbeState::kDof) throw UsageError("--state takes 5 comma-separated numbers (advance,rotation,omniplane,anteflex,lateral)");
    return probe::ProbeState::fromArray(a);
}

Json stateJson(const probe::ProbeState& s) {
    return {{"advance_mm", s.advanceMm}, {"rotation_deg", s.rotationDeg}, {"omniplane_deg", s.omniplaneDeg},
            {"anteflex_deg", s.anteflexDeg}, {"lateral_flex_deg", s.lateralFlexDeg}};
}

Json planeJson(const probe::ImagePlane& p) {
    auto v = [](const Vec3& x) { return Json::array({x.x(), x.y(), x.z()}); };
    return {{"origin_mm", v(p.originMm)}, {"lateral", v(p.lateral())}, {"axial", v(p.axial())}, {"elevation", v(p.elevation())}};
}

std::string visibleList(const views::Coverage& cov, double minFraction) {
    const auto& t = anatomy::TissueTable::defaultTable();
    std::string out;
    for (const auto& e : t.entries()) {
        if (e.id == anatomy::labels::kSoftTissue || e.id == anatomy::labels::kBackground) continue;
        if (cov[e.id] >= minFraction) out += (out.empty() ? "" : ", ") + e.display;
    }
    return out;
}

int cmdSimulate(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"view", "state", "size", "seed", "out", "prefix"}), {"all-views", "help"});
    if (args.has("help")) {
        std::cout << withPatientOptions(kSimulateUsage);
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    const int modes = int(args.has("view")) + int(args.has("all-views")) + int(args.has("state"));
    if (modes != 1) throw UsageError("give exactly one of --view, --all-views or --state");
    int width = 256, height = 256;
    if (args.has("size")) app::parseSize(args.get("size"), width, height, 64, 512);
    const uint64_t seed = uint64_t(args.getInt("seed", 0, 0, 1L << 62));
    const std::string outDir = args.get("out", "out/simulate");
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    std::vector<const views::ViewDefinition*> wanted;
    if (args.has("view")) wanted.push_back(&catalogue.find(args.get("view")));
    if (args.has("all-views"))
        for (const auto& v : catalogue.views()) wanted.push_back(&v);
    const probe::ProbeState explicitState = args.has("state") ? parseState(args.get("state")) : probe::ProbeState{};

    const LoadedPatient lp = loadPatient(args);
    fs::create_directories(outDir);
    const usim::Simulator sim(lp.patient);
    const views::ViewPlanner planner(*lp.patient);
    const auto& tissues = anatomy::TissueTable::defaultTable();

    struct Job {
        std::string prefix, viewId, caption;
        probe::ProbeState state;
    };
    std::vector<Job> jobs;
    for (const auto* v : wanted) {
        const views::PlannedView pv = planner.plan(*v);
        if (!pv.available()) {
            std::cerr << "tee-cli: " << v->name << " is unavailable for " << lp.patient->id() << ": " << pv.reason << "\n";
            if (!args.has("all-views")) return 1;
            continue;
        }
        if (!pv.ok()) std::cerr << "tee-cli: note: " << v->name << " is unreachable for " << lp.patient->id() << " (" << pv.reason << "); rendering the closest pose\n";
        jobs.push_back({args.get("prefix", "") .empty() || wanted.size() > 1 ? v->id : args.get("prefix"), v->id, v->name, pv.state});
    }
    if (args.has("state")) {
        const probe::ProbeState s = planner.kinematics().limits().clamp(explicitState);
        if (!(s == explicitState)) std::cerr << "tee-cli: note: state clamped to the probe limits: " << probe::toString(s) << "\n";
        jobs.push_back({args.get("prefix", "state"), "", "state", s});
    }
    std::vector<cv::Mat> tiles;
    std::vector<std::string> captions;
    for (const Job& job : jobs) {
        const probe::ProbePose pose = planner.kinematics().forward(job.state);
        const usim::UltrasoundImage img = sim.render(pose.plane, width, height, seed);
        const cv::Mat overlay = usim::labelOverlay(img.bmode, img.labels, tissues);
        const std::string base = (fs::path(outDir) / job.prefix).string();
        usim::writePngAtomic(base + "_bmode.png", img.bmode);
        usim::writePngAtomic(base + "_labels.png", img.labels);
        usim::writePngAtomic(base + "_overlay.png", overlay);
        const usim::SectorLayout layout = usim::SectorLayout::make(sim.config().sector, width, height);
        Json j = {{"patient", lp.patient->id()}, {"source", lp.source}, {"view", job.viewId}, {"state", stateJson(job.state)},
                  {"plane", planeJson(pose.plane)}, {"pressed_on_wall", pose.pressedOnWall},
                  {"image", {{"width", width}, {"height", height}, {"mm_per_pixel", layout.mmPerPixel},
                             {"sector_angle_deg", sim.config().sector.sectorAngleDeg}, {"depth_mm", sim.config().sector.depthMm},
                             {"seed", seed}}},
                  {"files", {{"bmode", base + "_bmode.png"}, {"labels", base + "_labels.png"}, {"overlay", base + "_overlay.png"}}}};
        writeFileAtomic(base + ".json", j.dump(2) + "\n");
        std::cout << (job.viewId.empty() ? "state" : job.caption) << ": " << base << "_bmode.png, _labels.png, _overlay.png, .json\n";
        cv::Mat bgr;
        cv::cvtColor(img.bmode, bgr, cv::COLOR_GRAY2BGR);
        tiles.push_back(bgr);
        tiles.push_back(overlay);
        captions.push_back(job.caption + " B-mode");
        captions.push_back(job.caption + " labels");
    }
    if (jobs.size() > 1) {
        const std::string path = (fs::path(outDir) / "views.png").string();
        usim::writePngAtomic(path, usim::montage(tiles, captions, 4));
        std::cout << "montage of " << jobs.size() << " views: " << path << "\n";
    }
    return 0;
}

int cmdPlan(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"json"}), {"help"});
    if (args.has("help")) {
        std::cout << withPatientOptions(kPlanUsage);
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    const LoadedPatient lp = loadPatient(args);
    const views::ViewPlanner planner(*lp.patient);
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    Json out = Json::array();
    std::printf("Standard views of %s (%s). The change column is the manoeuvre from the neighbouring view (from):\n"
                "advance mm (+ deeper), rotation deg (+ clockwise), anteflexion deg, lateral flexion deg.\n\n",
                lp.patient->id().c_str(), lp.source.c_str());
    std::printf("| view | omniplane deg | from | manoeuvre | change (adv, rot, ante, lat) | advance mm | rotation deg | anteflex deg | lateral deg | residual mm | status | visible structures |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    const auto fromOf = [&](const views::ViewDefinition& v) { return v.from.empty() ? nullptr : &catalogue.find(v.from); };
    for (const auto& group : catalogue.groups()) {
        std::printf("| **%s** | | | | | | | | | | | |\n", group.c_str());
        for (const auto* vp : catalogue.group(group)) {
            const views::ViewDefinition& v = *vp;
            const views::PlannedView pv = planner.plan(v);
            const std::string status = pv.ok() ? "ok" : std::string(views::toString(pv.status)) + ": " + pv.reason;
            Json row = {{"view", v.id}, {"name", v.name}, {"group", v.group}, {"from", v.from}, {"manoeuvre", v.manoeuvre},
                        {"status", views::toString(pv.status)}, {"reason", pv.reason}};
            const auto* from = fromOf(v);
            if (!pv.available()) {
                std::printf("| %s | %g-%g | %s | %s | | | | | | | %s | |\n", v.name.c_str(), v.omniplaneMinDeg, v.omniplaneMaxDeg,
                            from ? from->name.c_str() : "", v.manoeuvre.c_str(), status.c_str());
                out.push_back(row);
                continue;
            }
            std::string change;
            if (from) {
                const views::PlannedView ref = planner.plan(*from);
                char buf[96];
                std::snprintf(buf, sizeof buf, "%+.0f, %+.0f, %+.0f, %+.0f", pv.state.advanceMm - ref.state.advanceMm,
                              pv.state.rotationDeg - ref.state.rotationDeg, pv.state.anteflexDeg - ref.state.anteflexDeg,
                              pv.state.lateralFlexDeg - ref.state.lateralFlexDeg);
                change = buf;
            }
            std::printf("| %s | %.0f | %s | %s | %s | %.1f | %.1f | %.1f | %.1f | %.1f | %s | %s |\n", v.name.c_str(),
                        pv.state.omniplaneDeg, from ? from->name.c_str() : "", v.manoeuvre.c_str(), change.c_str(), pv.state.advanceMm,
                        pv.state.rotationDeg, pv.state.anteflexDeg, pv.state.lateralFlexDeg, pv.residualMm, status.c_str(),
                        visibleList(pv.coverage, v.minFraction).c_str());
            Json visible = Json::object();
            for (const auto& e : anatomy::TissueTable::defaultTable().entries())
                if (pv.coverage[e.id] >= v.minFraction) visible[e.name] = pv.coverage[e.id];
            row.update({{"state", stateJson(pv.state)}, {"residual_mm", pv.residualMm}, {"normal_residual_deg", pv.normalResidualDeg},
                        {"plane", planeJson(pv.plane)}, {"shows_required", pv.showsRequired()}, {"missing", pv.missing},
                        {"unexpected", pv.unexpected}, {"visible", visible}});
            out.push_back(row);
        }
    }
    if (args.has("json")) {
        writeFileAtomic(args.get("json"), Json{{"patient", lp.patient->id()}, {"views", out}}.dump(2) + "\n");
        std::printf("\nwritten: %s\n", args.get("json").c_str());
    }
    return 0;
}

// cohort info --nifti: the imported patient's structures and where each came from.
int cohortInfoOfImport(const app::Args& args) {
    const auto t0 = std::chrono::steady_clock::now();
    const LoadedPatient lp = loadPatient(args);
    const auto t1 = std::chrono::steady_clock::now();
    const anatomy::LabelVolume& v = lp.patient->labels();
    const auto h = v.histogram();
    std::printf("patient %s: %s\n", lp.patient->id().c_str(), lp.source.c_str());
    std::printf("volume %dx%dx%d voxels of %.2f mm; %zu triangles; %.1f MB; read and built in %.2f s%s\n", v.dims.x(), v.dims.y(),
                v.dims.z(), v.spacingMm.x(), lp.patient->triangleCount(), lp.patient->memoryBytes() / 1e6,
                std::chrono::duration<double>(t1 - t0).count(), lp.patient->hasCt() ? "; with CT intensities" : "");
    const auto& table = anatomy::TissueTable::defaultTable();
    for (const auto& s : lp.imported.sources) {
        if (s.label == 0) {
            std::printf("  %-24s %s\n", "(CT)", s.origin.c_str());
            continue;
        }
        std::printf("  %-24s %8.1f mL  %s\n", table[s.label].name.c_str(), h[s.label] * v.voxelVolumeMl(), s.origin.c_str());
    }
    return 0;
}

// cohort export: this project's label map, or TotalSegmentator's mask folders; optionally a synthetic CT.
int cohortExport(const app::Args& args, const anatomy::Cohort& cohort, const std::string& id) {
    const std::string format = args.get("format", "nifti");
    if (format != "nifti" && format != "totalsegmentator") throw UsageError("--format must be nifti or totalsegmentator");
    if (!args.has("out")) throw UsageError(format == "nifti" ? "cohort export needs --out PATH.nii.gz" : "cohort export needs --out DIR");
    if (args.has("no-extras") && format != "totalsegmentator") throw UsageError("--no-extras goes with --format totalsegmentator");
    const std::string out = args.get("out");
    const anatomy::Phantom ph = cohort.phantom(id);
    anatomy::NiftiWriteOptions ctWrite;
    ctWrite.description = "synthetic CT (HU) of " + id;
    if (format == "nifti") {
        if (fs::path(out).has_parent_path()) fs::create_directories(fs::path(out).parent_path());
        anatomy::writeNiftiLabels(out, ph.volume);
        anatomy::writeLandmarkSidecar(out, ph.landmarks);
        std::printf("%s: label map written to %s (landmarks: %s)\n", id.c_str(), out.c_str(), anatomy::landmarkSidecarPath(out).c_str());
    } else {
        anatomy::TotalSegmentatorExportOptions o;
        o.extras = !args.has("no-extras");
        ctWrite.orientation = o.orientation;
        const auto folders = anatomy::exportTotalSegmentator(ph.volume, out, o);
        std::printf("%s: TotalSegmentator-style masks written to", id.c_str());
        for (const auto& f : folders) std::printf(" %s", f.c_str());
        std::printf("\n");
    }
    if (args.has("ct-out")) {
        const std::string ct = args.get("ct-out");
        if (fs::path(ct).has_parent_path()) fs::create_directories(fs::path(ct).parent_path());
        anatomy::writeNiftiInt16(ct, ph.volume, anatomy::syntheticCt(ph.volume, cohort.entry(id).seed), ctWrite);
        std::printf("%s: synthetic CT written to %s\n", id.c_str(), ct.c_str());
    }
    return 0;
}

int cmdCohort(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"split", "out", "format", "ct-out"}), {"help", "no-extras"});
    if (args.has("help")) {
        std::cout << kCohortUsage;
        return 0;
    }
    if (args.positional().size() != 1) throw UsageError("cohort needs one action: list, info or export");
    const std::string action = args.positional().front();
    if (action == "info" && args.has("nifti")) return cohortInfoOfImport(args);
    if (args.has("nifti") || args.has("labels") || args.has("ct") || args.has("voxel-mm"))
        throw UsageError("--nifti, --labels, --ct and --voxel-mm go with 'cohort info' only");
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    if (action == "list") {
        std::vector<anatomy::CohortEntry> entries = cohort->entries();
        if (args.has("split")) entries = cohort->split(anatomy::parseSplit(args.get("split")));
        const auto& c = cohort->config();
        std::printf("# cohort %s: %d train / %d val / %d test; default patient %s\n", c.name.c_str(), c.trainCount,
                    c.validationCount, c.testCount, cohort->defaultPatientId().c_str());
        for (const auto& e : entries) std::printf("%s %s\n", e.id.c_str(), anatomy::toString(e.split));
        return 0;
    }
    const std::string id = args.get("patient", cohort->defaultPatientId());
    if (action == "info") {
        const auto t0 = std::chrono::steady_clock::now();
        anatomy::Phantom ph = cohort->phantom(id);
        const auto t1 = std::chrono::steady_clock::now();
        auto p = anatomy::Patient::fromLabelVolume(id, ph.volume, ph.landmarks);
        const auto t2 = std::chrono::steady_clock::now();
        const auto h = ph.volume.histogram();
        std::printf("patient %s (%s split)\n", id.c_str(), anatomy::toString(cohort->entry(id).split));
        std::printf("volume %dx%dx%d voxels of %.2f mm; %zu triangles; %.1f MB\n", ph.volume.dims.x(), ph.volume.dims.y(),
                    ph.volume.dims.z(), ph.volume.spacingMm.x(), p->triangleCount(), p->memoryBytes() / 1e6);
        std::printf("label map %.3f s, meshes + centreline %.3f s\n", std::chrono::duration<double>(t1 - t0).count(),
                    std::chrono::duration<double>(t2 - t1).count());
        for (const auto& e : anatomy::TissueTable::defaultTable().entries())
            if (h[e.id]) std::printf("  %-24s %8.1f mL\n", e.name.c_str(), h[e.id] * ph.volume.voxelVolumeMl());
        return 0;
    }
    if (action == "export") return cohortExport(args, *cohort, id);
    throw UsageError("unknown cohort action '" + action + "' (expected list, info or export)");
}

// Resident set size of this process, MB (from /proc/self/statm).
double residentMb() {
    long pages = 0, resident = 0;
    if (FILE* f = std::fopen("/proc/self/statm", "r")) {
        if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
        std::fclose(f);
    }
    return resident * double(sysconf(_SC_PAGESIZE)) / 1e6;
}

volatile std::sig_atomic_t g_stop = 0;

// tee-cli bench --train: real training (crl-ba, 8 environments on 8 training patients, 0.1
// updates per step, the trainer's default threads) for --seconds (default 120) in a scratch
// run directory; prints the environment steps and updates per second of the learning phase
// (after the random-action warm-up), from the run's metrics.
int benchTraining(const app::Args& args) {
    const double seconds = args.getDouble("seconds", 120.0);
    if (!(seconds > 0 && seconds <= 3600)) throw UsageError("--seconds must be in (0, 3600]");
    rl::TrainConfig c;
    c.maxPatients = int(args.getInt("patients", 8, 2, 653));
    c.updatesPerStep = args.getDouble("updates-per-step", 0.1);
    c.learnerThreads = int(args.getInt("threads", c.learnerThreads, 1, 64));
    c.totalSteps = 1L << 40;
    c.logEverySteps = 400;
    c.validate();
    const fs::path dir = fs::temp_directory_path() / ("tee-bench-train-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    rl::Trainer t(c, dir.string());
    const auto t0 = std::chrono::steady_clock::now();
    t.run([&] { return g_stop != 0 || std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > seconds; }, {});
    std::vector<Json> recs;
    std::ifstream in(rl::RunFiles::metrics(dir.string()));
    for (std::string line; std::getline(in, line);)
        if (!line.empty()) recs.push_back(Json::parse(line));
    fs::remove_all(dir);
    // The learning phase: from the first record with updates to the last.
    auto first = std::find_if(recs.begin(), recs.end(), [](const Json& r) { return r.value("updates", 0) > 0; });
    if (first == recs.end() || first + 1 >= recs.end()) throw Error("bench --train: the run did not reach its learning phase; give more --seconds");
    const Json& a = *first;
    const Json& b = recs.back();
    const double dt = b["time_s"].get<double>() - a["time_s"].get<double>();
    const double steps = double(b["env_steps"].get<int64_t>() - a["env_steps"].get<int64_t>());
    const double updates = double(b["updates"].get<int64_t>() - a["updates"].get<int64_t>());
    std::printf("training crl-ba, %d environments on %d patients, %d environment thread(s), %d learner thread(s), %.2f updates/step:\n",
                c.numEnvs, c.maxPatients, c.threads, c.learnerThreads, c.updatesPerStep);
    std::printf("  %.1f environment steps/s, %.2f updates/s over %.0f s of learning (%.0f s in all, warm-up %lld random steps)\n",
                steps / dt, updates / dt, dt, b["time_s"].get<double>(), (long long)c.learningStarts);
    return 0;
}

int cmdBench(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"cohort", "patient", "seconds", "preset", "threads", "encoder", "updates", "patients", "updates-per-step", "polar-grid"}, {"help", "learner", "env", "profile", "reference", "train"});
    if (args.has("help")) {
        std::cout << kBenchUsage;
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    const double seconds = args.getDouble("seconds", 3.0);
    if (!(seconds > 0 && seconds <= 600)) throw UsageError("--seconds must be in (0, 600]");
    usim::SimulatorConfig simConfig;  // the image benchmark's
    simConfig.sector.polarGrid = args.get("polar-grid", simConfig.sector.polarGrid);
    try {
        simConfig.validate();
    } catch (const Error& e) {
        throw UsageError(std::string("--polar-grid: ") + e.what());
    }
    std::printf("%s\n", ompWaitPolicyDescription().c_str());
    if (args.has("env")) {
        // Environment steps per second: 8 environments on 2 training patients, random actions,
        // 64x64 observations, after the patients are built (building is not timed).
        auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
        const auto train = cohort->split(anatomy::Split::Train);
        const std::vector<std::string> ids = {train.at(0).id, train.at(1).id};
        auto bank = std::make_shared<const env::PatientBank>(cohort);
        for (const auto& id : ids) bank->get(id);
        for (int threads : {1, 2}) {
            env::VectorEnv venv(bank, ids, env::EnvConfig{}, 8, 1, threads);
            venv.resetAll();
            Rng rng(1);
            std::vector<std::array<double, 5>> acts(8);
            long steps = 0;
            const auto t0 = std::chrono::steady_clock::now();
            double elapsed = 0;
            while (elapsed < seconds) {
                for (auto& a : acts)
                    for (auto& x : a) x = rng.uniform(-1, 1);
                venv.stepAll(acts);
                steps += 8;
                elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            }
            std::printf("environment, 8 envs, 64x64 observations, %d thread(s): %.0f steps/s\n", threads, steps / elapsed);
        }
        return 0;
    }
    if (args.has("train")) return benchTraining(args);
    if (args.has("learner")) {
        rl::CrlConfig cfg = rl::CrlConfig::fromPreset(args.get("preset", "crl-ba"));
        cfg.encoder = args.get("encoder", cfg.encoder);
        cfg.validate();
        const int threads = int(args.getInt("threads", 1, 1, 64));
        if (args.has("profile")) {
            std::fputs(rl::profileLearner(cfg, threads, int(args.getInt("updates", 10, 1, 1000))).c_str(), stdout);
            return 0;
        }
        if (args.has("reference")) {
            // The previous critic pass on the same settings first, for a comparison in one run.
            const rl::LearnerBenchFigures r = rl::benchmarkLearner(cfg, threads, seconds, true);
            std::printf("previous implementation: %.2f updates/s (%.0f ms/update over %d updates)\n", r.updatesPerSec,
                        1000.0 / r.updatesPerSec, r.updates);
        }
        const rl::LearnerBenchFigures f = rl::benchmarkLearner(cfg, threads, seconds);
        std::printf("learner %s, %s encoder, batch %d, %dx%d observations, K = %d, %d torch thread(s), %lld parameters:\n",
                    cfg.preset.c_str(), cfg.encoder.c_str(), cfg.batchSize, cfg.observationSize, cfg.observationSize, cfg.augmentations, threads,
                    (long long)f.parameters);
        std::printf("  %.2f updates/s (%.0f ms/update over %d updates)\n", f.updatesPerSec, 1000.0 / f.updatesPerSec, f.updates);
        if (f.flopsPerUpdate > 0) {
            std::printf("  %.2f GFLOP per update (forward + backward, from the layer shapes): %.1f GFLOP/s achieved\n",
                        f.flopsPerUpdate / 1e9, f.achievedGflops);
            std::printf("  GEMM peak %.1f GFLOP/s (torch::mm %s on %d thread(s)): %.0f %% of the roofline\n", f.gemmPeakGflops,
                        f.gemmShape.c_str(), threads, 100.0 * f.achievedGflops / std::max(f.gemmPeakGflops, 1e-9));
        }
        return 0;
    }
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    const std::string id = args.get("patient", cohort->defaultPatientId());

    anatomy::TissueTable::defaultTable();  // loaded before the baseline
    const double rssBefore = residentMb();
    const auto t0 = std::chrono::steady_clock::now();
    anatomy::Phantom ph = cohort->phantom(id);
    const auto t1 = std::chrono::steady_clock::now();
    auto patient = anatomy::Patient::fromLabelVolume(id, std::move(ph.volume), ph.landmarks);
    const auto t2 = std::chrono::steady_clock::now();
    const usim::Simulator sim(patient, simConfig);
    const auto t3 = std::chrono::steady_clock::now();
    const double rssPatient = residentMb() - rssBefore;

    const views::ViewPlanner planner(*patient);
    std::vector<probe::ImagePlane> planes;
    for (const auto& pv : planner.planAll())
        if (pv.available()) planes.push_back(pv.plane);
    const usim::SimBenchFigures f = usim::benchmarkSimulator(sim, planes, seconds);
    std::printf("patient %s: generation %.3f s (label map %.3f s, meshes %.3f s, ray-tracing scene %.3f s)\n", id.c_str(),
                std::chrono::duration<double>(t3 - t0).count(), std::chrono::duration<double>(t1 - t0).count(),
                std::chrono::duration<double>(t2 - t1).count(), std::chrono::duration<double>(t3 - t2).count());
    std::printf("patient %s: %d triangles; volume + meshes %.1f MB; resident growth with BVH %.1f MB\n", id.c_str(),
                f.triangles, patient->memoryBytes() / 1e6, rssPatient);
    std::printf("simulation, one thread, %d standard-view planes (polar grid \"%s\"):\n", int(planes.size()),
                sim.config().sector.polarGrid.c_str());
    const auto g128 = sim.polarGrid(128, 128), g512 = sim.polarGrid(512, 512);
    std::printf("  128x128: %8.1f images/s (%.3f ms/image; %d lines x %d samples, %d sub-rays per line)\n", f.imagesPerSec128,
                f.msPer128, g128.lines, g128.samples, g128.subRays);
    std::printf("  512x512: %8.1f frames/s (%.3f ms/frame; %d lines x %d samples, %d sub-rays per line)\n", f.framesPerSec512,
                f.msPer512, g512.lines, g512.samples, g512.subRays);
    return 0;
}

} // namespace

// Episodes as the model's training run had them: its action scale, observation size, episode
// length and simulator, and (unless the user gave --cross-views) cross goals between its start views.
void evaluateAsTrained(eval::EvalConfig& c, const Json& extra, int observationSize, const usim::SimulatorConfig& sim,
                       bool crossViewsFromModel) {
    const Json e = extra.value("train_config", Json::object()).value("env", Json::object());
    if (e.contains("action_scale")) {
        const auto a = e["action_scale"].get<std::vector<double>>();
        if (a.size() == 5) c.env.actionScale = {a[0], a[1], a[2], a[3], a[4]};
    }
    if (crossViewsFromModel && e.contains("start_views") && e["start_views"].is_array()) {
        std::vector<std::string> trained;
        for (const auto& v : e["start_views"])
            if (v.is_string() && v.get<std::string>() != "me_5ch") trained.push_back(v.get<std::string>());
        if (trained.size() >= 2) c.crossViews = trained;
    }
    c.env.observationSize = observationSize;
    c.env.episodeLength = e.value("episode_length", c.env.episodeLength);
    c.sim = sim;
}

// A model the evaluator's worker threads share, one call at a time.
struct SharedModel {
    std::shared_ptr<rl::Agent> agent;
    std::shared_ptr<std::mutex> mutex = std::make_shared<std::mutex>();
};

// The goal score from which `mode` takes the critic search's move for the model at `path`
// (eval::searchFromScore with the calibration in its header `extra`); the hybrid without a
// calibration is a usage error naming the remedy.
double searchFromScoreOf(eval::GuidanceMode mode, const Json& extra, const std::string& path, const std::string& option) {
    if (mode != eval::GuidanceMode::Hybrid) return eval::searchFromScore(mode, nullptr);
    if (!extra.contains(eval::kGoalConfidenceKey))
        throw UsageError(path + ": " + option + " needs a calibrated model (tee-cli calibrate --model " + path + ")");
    const eval::GoalConfidence cal = eval::GoalConfidence::fromJson(extra.at(eval::kGoalConfidenceKey), path + ": goal_confidence");
    return eval::searchFromScore(mode, &cal);
}

// The near score guideHybrid takes for `mode`'s suggestion (nearScore: the hybrid's).
double nearScoreOf(eval::GuidanceMode mode, double nearScore) {
    if (mode == eval::GuidanceMode::Search) return -std::numeric_limits<double>::infinity();
    return mode == eval::GuidanceMode::Hybrid ? nearScore : std::numeric_limits<double>::infinity();
}

// A CRL model's reading, one call at a time.
eval::ReadingFn modelReading(const SharedModel& model, const std::shared_ptr<rl::CrlAgent>& crl, double near) {
    return [model, crl, near](const cv::Mat& o, const cv::Mat& g) {
        std::lock_guard lock(*model.mutex);
        return crl->guideHybrid(o.data, g.data, near);
    };
}

// Models as one evaluation policy: `byView` maps a goal view to its model ("" for every
// view: a goal-conditioned model). `mode`: the actor, the critic-guided action selection, or
// the hybrid of both (the search from goal score `nearScore` up). It acts for one episode
// (make) and for the evaluator's lockstep episodes at once (batch: one forward pass per model
// and step).
eval::NamedPolicy modelPolicy(const std::string& name, const std::map<std::string, SharedModel>& byView,
                              eval::GuidanceMode mode = eval::GuidanceMode::Actor, double nearScore = 0) {
    const bool search = mode == eval::GuidanceMode::Search, hybrid = mode == eval::GuidanceMode::Hybrid;
    for (const auto& [view, m] : byView)
        if ((search || hybrid) && !std::dynamic_pointer_cast<rl::CrlAgent>(m.agent))
            throw Error(name + ": " + eval::guidanceModeName(mode) + " needs a CRL model (this one is " + m.agent->config().preset + ")");
    auto find = [byView](const std::string& view) -> std::optional<SharedModel> {
        auto it = byView.find(view);
        if (it == byView.end()) it = byView.find("");
        if (it == byView.end()) return std::nullopt;
        return it->second;
    };
    auto toDouble = [](const std::array<float, 5>& a) { return std::array<double, 5>{a[0], a[1], a[2], a[3], a[4]}; };
    eval::NamedPolicy p;
    p.name = name;
    p.make = [find, search, hybrid, nearScore, toDouble](uint64_t, const std::string& view) {
        const std::optional<SharedModel> m = find(view);
        if (!m) return eval::PolicyFn();
        return eval::PolicyFn([m = *m, search, hybrid, nearScore, toDouble](const cv::Mat& o, const cv::Mat& g) {
            std::lock_guard lock(*m.mutex);
            if (hybrid) return std::static_pointer_cast<rl::CrlAgent>(m.agent)->guideHybrid(o.data, g.data, nearScore).action;
            return toDouble(search ? std::static_pointer_cast<rl::CrlAgent>(m.agent)->actBySearch(o.data, g.data)
                                   : m.agent->act(o.data, g.data, true));
        });
    };
    p.batch = [find, search, hybrid, nearScore, toDouble, name](const std::vector<std::string>& views, const std::vector<cv::Mat>& obs,
                                                                const std::vector<cv::Mat>& goals) {
        std::map<rl::Agent*, std::pair<SharedModel, std::vector<size_t>>> groups;  // the episodes of each model
        for (size_t i = 0; i < views.size(); ++i) {
            const std::optional<SharedModel> m = find(views[i]);
            if (!m) throw Error(name + ": no model for goal view " + views[i]);
            auto& group = groups[m->agent.get()];
            group.first = *m;
            group.second.push_back(i);
        }
        std::vector<std::array<double, 5>> out(views.size());
        for (const auto& [agent, group] : groups) {
            const auto& [m, idx] = group;
            std::vector<const uint8_t*> o, g;
            for (size_t i : idx) o.push_back(obs[i].data), g.push_back(goals[i].data);
            std::lock_guard lock(*m.mutex);
            const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(m.agent);
            const auto a = hybrid ? crl->actHybridBatch(o, g, nearScore) : search ? crl->actBySearchBatch(o, g) : m.agent->actBatch(o, g, true);
            for (size_t k = 0; k < idx.size(); ++k) out[idx[k]] = toDouble(a[k]);
        }
        return out;
    };
    // What a goal-conditioned CRL model reads at each episode's start (the unsure rule's data).
    if (byView.size() == 1 && byView.count(""))
        if (const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(byView.at("").agent)) {
            const eval::ReadingFn read = modelReading(byView.at(""), crl, nearScoreOf(mode, nearScore));
            p.read = [read](const env::PatientContext&, const probe::ProbeState&, const probe::ImagePlane&, const cv::Mat& o,
                            const cv::Mat& g) { return read(o, g); };
        }
    return p;
}

// The model's reading at an episode's start with the forecasts of its guidance from there (the
// trainer's "unsure" data): NamedPolicy::read for the calibration's actor. The forecast's
// figures are the image-only goal's (run to its end, as the trainer runs it without a pose);
// whether it reaches the goal comes from the one checked against the goal's pose (stopping
// there, as the trainer runs it for a goal with a pose).
void readWithForecast(eval::NamedPolicy& p, const SharedModel& model, const probe::ActionScale& step) {
    const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(model.agent);
    if (!crl) return;
    const eval::ReadingFn read = modelReading(model, crl, nearScoreOf(eval::GuidanceMode::Actor, 0));
    const int side = crl->config().observationSize;
    p.read = [read, step, side](const env::PatientContext& ctx, const probe::ProbeState& s, const probe::ImagePlane& goalPlane,
                                const cv::Mat& o, const cv::Mat& g) {
        env::PolicyReading r = read(o, g);
        eval::forecastGuidance(ctx, s, g, read, step, side).fillEnd(r);
        eval::forecastGuidance(ctx, s, g, read, step, side, &goalPlane).fillPoseCheck(r);
        return r;
    };
}

// The model as the trainer guides with it (eval/trainer_guidance.h): the observation rendered
// as the window renders it, `mode`'s suggestion with its forecast (computed again only where
// the probe leaves the forecast path), through the trainer's gating (no move while unsure,
// hold still at the goal); as the trainer's autopilot does, the episode ends where the probe
// first reaches the goal.
eval::NamedPolicy trainerPolicy(const std::string& name, const SharedModel& model, eval::GuidanceMode mode, double nearScore,
                                const std::optional<eval::GoalConfidence>& calibration, const probe::ActionScale& step) {
    const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(model.agent);
    if (!crl) throw Error(name + ": --as-trainer needs a CRL model (this one is " + model.agent->config().preset + ")");
    const eval::ReadingFn read = modelReading(model, crl, nearScoreOf(mode, nearScore));
    const int side = crl->config().observationSize;
    eval::NamedPolicy p;
    p.name = name;
    p.stopAtGoal = true;
    p.make = [](uint64_t, const std::string&) { return eval::PolicyFn([](const cv::Mat&, const cv::Mat&) { return std::array<double, 5>{}; }); };
    p.makeWithState = [read, side, step, calibration](uint64_t, const std::string&) {
        // Every goal here has a pose, not reached while the episode runs (it ends there: stopAtGoal).
        auto pipeline = std::make_shared<eval::TrainerGuidance>(calibration);
        auto forecast = std::make_shared<std::shared_ptr<const eval::GuidanceForecast>>();  // the episode's last forecast
        return eval::NamedPolicy::StatePolicyFn([read, side, step, pipeline, forecast](const env::PatientContext& ctx, const probe::ProbeState& s,
                                                                                      const probe::ImagePlane& goalPlane, const cv::Mat&,
                                                                                      const cv::Mat& g) {
            eval::TrainerReading r = eval::readAsTrainer(ctx, s, g, read, step, side, &goalPlane, *forecast);
            *forecast = r.forecast;
            return pipeline->next(r.reading, false).action;
        });
    };
    return p;
}

// The evaluation's options (but the models and the output): goals, patients, cross views.
eval::EvalConfig evalConfigOf(const app::Args& args) {
    eval::EvalConfig c;
    c.cohort = args.get("cohort", "default");
    anatomy::Cohort::byName(c.cohort);
    c.split = args.get("split", "test");
    anatomy::parseSplit(c.split);
    c.maxPatients = int(args.getInt("patients", 0, 0, 100000));
    c.runs = int(args.getInt("runs", 10, 1, 10000));
    c.threads = int(args.getInt("threads", 2, 1, 64));
    c.seed = uint64_t(args.getInt("seed", 2024, 0, 1L << 62));
    if (c.cohort == "laa") c.goalTypes = {"laa"};
    if (args.has("goals")) {
        c.goalTypes.clear();
        std::stringstream ss(args.get("goals"));
        std::string g;
        while (std::getline(ss, g, ',')) c.goalTypes.push_back(g);
    }
    c.crossSteps = int(args.getInt("cross-steps", c.crossSteps, 1, 100000));
    c.goalFile = args.get("goal-file", "");
    if (!c.goalFile.empty() && !std::count(c.goalTypes.begin(), c.goalTypes.end(), "custom"))
        throw UsageError("--goal-file is for --goals custom");
    if (args.has("cross-views")) {
        c.crossViews.clear();
        const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
        for (const auto& v : args.getList("cross-views")) {
            try {
                c.crossViews.push_back(catalogue.find(v).id);
            } catch (const Error& e) {
                throw UsageError(std::string("--cross-views: ") + e.what());
            }
        }
        if (std::count(c.crossViews.begin(), c.crossViews.end(), "me_5ch"))
            throw UsageError("--cross-views: me_5ch is a goal only (never a start: it is the unseen view)");
    }
    return c;
}

// The model's rows: its actor unless --guidance says otherwise, and the search with --search.
std::vector<eval::GuidanceMode> guidanceModesOf(const app::Args& args) {
    std::vector<eval::GuidanceMode> guidances;
    for (const auto& key : args.has("guidance") ? args.getList("guidance") : std::vector<std::string>{"actor"}) {
        try {
            const eval::GuidanceMode m = eval::guidanceModeFromKey(key);
            if (std::find(guidances.begin(), guidances.end(), m) != guidances.end()) throw UsageError("--guidance: " + key + " twice");
            guidances.push_back(m);
        } catch (const UsageError&) {
            throw;
        } catch (const Error& e) {
            throw UsageError(std::string("--guidance: ") + e.what());
        }
    }
    if (guidances.empty()) throw UsageError("--guidance needs at least one of actor, search, hybrid");
    if (args.has("search") && std::find(guidances.begin(), guidances.end(), eval::GuidanceMode::Search) == guidances.end())
        guidances.push_back(eval::GuidanceMode::Search);
    return guidances;
}

// The trainer's goal-confidence meter of a calibrated CRL model, read the way the trainer
// reads it (the critic's goal score over the search's candidates); none for other models.
eval::MeterFn modelMeter(const SharedModel& model, const Json& extra, const std::string& path) {
    const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(model.agent);
    if (!crl || !extra.contains(eval::kGoalConfidenceKey)) return {};
    const eval::GoalConfidence cal = eval::GoalConfidence::fromJson(extra.at(eval::kGoalConfidenceKey), path + ": goal_confidence");
    return [model, crl, cal](const cv::Mat& o, const cv::Mat& g) {
        std::lock_guard lock(*model.mutex);
        const rl::CrlAgent::Guidance r = crl->guide(o.data, g.data, true);
        // A rule that reads the forecast is the trainer's (the --as-trainer rows): the meter is its band.
        const bool readsForecast = cal.unsureRule && cal.unsureRule->needsForecast();
        return !readsForecast && cal.unsure(r) ? eval::MeterReading::Unsure : eval::MeterReading(int(cal.band(r.goalScore)));
    };
}

// results.md (the tables, under the warnings and the goals left out), episodes.csv and the plots.
void writeEvalResults(const eval::EvalResult& r, const std::vector<std::string>& warnings, const std::string& out) {
    std::string md = r.markdown();
    if (!r.skippedGoals.empty()) {
        std::string list;
        for (const auto& g : r.skippedGoals) list += (list.empty() ? "" : ", ") + g;
        md = "> Not evaluated (no ground-truth pose on this cohort's patients): " + list + ".\n\n" + md;
    }
    for (const auto& w : warnings) md = "> **Warning:** " + w + ".\n\n" + md;
    std::printf("\n%s", md.c_str());
    writeFileAtomic(out + "/results.md", md);
    writeFileAtomic(out + "/episodes.csv", r.csv());
    r.writePlots(out + "/errors_");
}

int cmdEval(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"model", "baselines", "cohort", "split", "patients", "runs", "goals", "episode-length", "threads", "seed", "out",
                                "cross-views", "cross-steps", "goal-file", "guidance"},
                         {"help", "search", "resume", "as-trainer"});
    if (args.has("help")) {
        std::cout << kEvalUsage;
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    if (!args.has("out")) throw UsageError("eval needs --out DIR");
    eval::EvalConfig c = evalConfigOf(args);
    std::vector<eval::NamedPolicy> policies;
    rl::setTorchThreads(1);
    // The environment of the first model's training run (episode length, action scale); every
    // model compared on the same episodes must share the action scale.
    std::optional<std::array<double, 5>> actionScale;
    bool haveEnv = false;
    std::vector<std::string> warnings;  // models trained on another anatomy version
    // The evaluation's journal knows the model files by the bytes that were loaded (a training
    // run rewrites its model.teemodel: the same path may hold another model on --resume).
    Json modelFiles = Json::object();
    auto fileDigest = [](const std::string& path) {
        std::ifstream in(path, std::ios::binary);
        const std::string bytes((std::istreambuf_iterator<char>(in)), {});
        return Json{{"file", fs::path(path).filename().string()}, {"bytes", bytes.size()}, {"digest", Digest().add(bytes.data(), bytes.size()).hex()}};
    };
    auto load = [&](const std::string& path, const char* option) {
        Json extra;
        const Json digest = fileDigest(path);
        std::shared_ptr<rl::Agent> agent = rl::loadAgent(path, &extra);
        if (fileDigest(path) != digest)
            throw Error(path + ": the file changed while it was read (is a training run writing it?); evaluate a copy of it");
        modelFiles[option].push_back(digest);
        const Json e = extra.value("train_config", Json::object()).value("env", Json::object());
        if (e.contains("action_scale")) {
            const auto a = e["action_scale"].get<std::vector<double>>();
            if (a.size() == 5) {
                const std::array<double, 5> scale{a[0], a[1], a[2], a[3], a[4]};
                if (actionScale && *actionScale != scale)
                    throw Error(path + ": trained with another action scale than the other models; they cannot share episodes");
                actionScale = scale;
            }
        }
        // Observations rendered as in the model's training run (its simulator config); the
        // patients are this build's, so a model of another anatomy version gets a warning.
        const usim::SimulatorConfig sim = rl::simulatorOfModel(extra, path);
        if (const std::string w = rl::anatomyMismatchWarning(extra, path); !w.empty()) {
            std::cerr << "tee-cli: warning: " << w << "\n";
            warnings.push_back(w);
        }
        if (!haveEnv) {
            evaluateAsTrained(c, extra, agent->config().observationSize, sim, !args.has("cross-views"));
            haveEnv = true;
        } else if (agent->config().observationSize != c.env.observationSize) {
            throw Error(path + ": observation size " + std::to_string(agent->config().observationSize) + " differs from the other models'");
        } else if (sim.toJson() != c.sim.toJson()) {
            throw Error(path + ": trained with another simulator configuration than the other models (polar grid \"" +
                        sim.sector.polarGrid + "\" vs \"" + c.sim.sector.polarGrid + "\"); evaluate them apart");
        }
        return std::make_pair(agent, extra);
    };
    // A model of another anatomy version is marked in its rows too (beside the warning above the tables).
    auto marked = [](std::string name, const Json& extra) {
        const int v = rl::anatomyVersionOfModel(extra);
        return v == anatomy::kAnatomyVersion ? name : name + " (anatomy v" + std::to_string(v) + ")";
    };
    if ((args.has("search") || args.has("guidance") || args.has("as-trainer")) && !args.has("model"))
        throw UsageError("--search, --guidance and --as-trainer need --model");
    const std::vector<eval::GuidanceMode> guidances = guidanceModesOf(args);
    if (args.has("model")) {
        const std::vector<std::string> paths = args.getList("model");
        if (paths.empty()) throw UsageError("--model needs a file");
        for (const auto& path : paths) {
            auto [agent, extra] = load(path, "model");
            if (!agent->goalConditioned())
                throw UsageError(path + ": a per-view " + agent->config().preset + " model; pass it with --baselines");
            // Several models: each row names its file.
            const std::string name = marked(
                agent->config().preset + (paths.size() > 1 ? " [" + fs::path(path).stem().string() + "]" : std::string()), extra);
            const SharedModel model{agent};
            const eval::MeterFn meter = modelMeter(model, extra, path);
            for (const eval::GuidanceMode g : guidances) {
                if (g == eval::GuidanceMode::Actor) {
                    policies.push_back(modelPolicy(name, {{"", model}}));
                } else {
                    const double nearScore = searchFromScoreOf(g, extra, path, "--guidance hybrid");
                    policies.push_back(modelPolicy(name + " + " + eval::guidanceModeName(g), {{"", model}}, g, nearScore));
                }
                policies.back().meter = meter;
            }
            if (args.has("as-trainer")) {
                std::optional<eval::GoalConfidence> cal;
                if (extra.contains(eval::kGoalConfidenceKey))
                    cal = eval::GoalConfidence::fromJson(extra.at(eval::kGoalConfidenceKey), path + ": goal_confidence");
                for (const eval::GuidanceMode g : guidances) {
                    const double nearScore = g == eval::GuidanceMode::Hybrid ? searchFromScoreOf(g, extra, path, "--guidance hybrid") : 0;
                    const std::string row = g == eval::GuidanceMode::Actor ? name : name + " + " + eval::guidanceModeName(g);
                    // The same suggestions ungated but stopping at the goal: what the gating costs.
                    policies.push_back(modelPolicy(row + " stopping at the goal", {{"", model}}, g, nearScore));
                    policies.back().stopAtGoal = true;
                    policies.back().meter = meter;
                    policies.push_back(trainerPolicy(row + " as the trainer", model, g, nearScore, cal, c.env.actionScale));
                    policies.back().meter = meter;
                }
            }
        }
    }
    if (args.has("baselines")) {
        std::map<std::string, std::map<std::string, SharedModel>> byKind;  // kind -> view -> model
        std::vector<std::string> order;
        for (const auto& path : args.getList("baselines")) {
            auto [agent, extra] = load(path, "baselines");
            const std::string kind = marked(agent->config().preset, extra), view = extra.value("view", "");
            if (agent->goalConditioned() || view.empty())
                throw UsageError(path + ": not a per-view baseline model (pass goal-conditioned models with --model)");
            if (byKind[kind].count(view)) throw UsageError(path + ": a second " + kind + " model for " + view);
            if (std::find(order.begin(), order.end(), kind) == order.end()) order.push_back(kind);
            byKind[kind][view] = SharedModel{agent};
        }
        for (const auto& kind : order) policies.push_back(modelPolicy(kind, byKind[kind]));
    }
    c.env.episodeLength = int(args.getInt("episode-length", c.env.episodeLength, 1, 100000));
    policies.push_back(eval::stayStillPolicy());
    policies.push_back(eval::randomPolicy());
    try {
        c.validate();
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    const std::string out = args.get("out");
    fs::create_directories(out);
    eval::EvalJournal journal{out + "/journal.jsonl", modelFiles, args.has("resume")};
    eval::EvalResult r;
    try {
        r = eval::evaluate(c, policies, [](const std::string& l) { std::printf("%s\n", l.c_str()); std::fflush(stdout); }, &journal);
    } catch (const eval::GoalTypeError& e) {
        throw UsageError(std::string(e.what()) + "; goal types: " + eval::goalTypeList());
    } catch (const eval::JournalMismatchError& e) {
        throw UsageError(e.what());
    }
    writeEvalResults(r, warnings, out);
    std::printf("\nwritten: %s/results.md, %s/episodes.csv, %s/errors_*.png\n", out.c_str(), out.c_str(), out.c_str());
    return 0;
}

int cmdAverage(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"out", "described-by"}, {"help"});
    if (args.has("help")) {
        std::cout << kAverageUsage;
        return 0;
    }
    if (!args.has("out")) throw UsageError("average needs --out MODEL");
    if (args.positional().empty()) throw UsageError("average needs at least one input model");
    for (const auto& p : args.positional())
        if (fs::absolute(p) == fs::absolute(args.get("out"))) throw UsageError(p + " is both an input and the output");
    rl::averageModelFiles(args.positional(), args.get("out"), args.get("described-by", ""));
    std::printf("averaged %zu models -> %s\n", args.positional().size(), args.get("out").c_str());
    return 0;
}


// --world-size N --rank R --master HOST:PORT [--dist-timeout S]; without them torchrun's
// WORLD_SIZE, RANK, MASTER_ADDR and MASTER_PORT.
rl::DistConfig distConfigOf(const app::Args& args) {
    rl::DistConfig d = rl::DistConfig::fromEnvironment();
    if (args.has("world-size")) d.worldSize = int(args.getInt("world-size", 1, -1000000, 1000000));
    if (args.has("rank")) d.rank = int(args.getInt("rank", 0, -1000000, 1000000));
    if (args.has("master")) {
        const std::string m = args.get("master");
        const auto colon = m.rfind(':');
        if (colon == std::string::npos || colon == 0 || colon + 1 == m.size())
            throw UsageError("--master must be HOST:PORT (got '" + m + "')");
        d.masterAddr = m.substr(0, colon);
        try {
            size_t used = 0;
            d.masterPort = std::stoi(m.substr(colon + 1), &used);
            if (used != m.size() - colon - 1) throw std::invalid_argument(m);
        } catch (const std::exception&) {
            throw UsageError("--master must be HOST:PORT with a numeric port (got '" + m + "')");
        }
    }
    d.portFile = args.get("master-port-file", d.portFile);
    d.timeoutS = args.getDouble("dist-timeout", d.timeoutS);
    d.validate();
    return d;
}

// The run options of `train` applied on top of `c`: an option not given keeps c's value.
void applyTrainOptions(const app::Args& args, rl::TrainConfig& c) {
    if (args.has("preset")) {
        try {
            c.crl = rl::CrlConfig::fromPreset(args.get("preset"));
        } catch (const Error& e) {
            throw UsageError(e.what());
        }
    }
    c.view = args.get("view", c.view);
    c.cohort = args.get("cohort", c.cohort);
    anatomy::Cohort::byName(c.cohort);
    c.split = args.get("split", c.split);
    anatomy::parseSplit(c.split);
    if (args.has("start-views")) c.env.startViews = args.getList("start-views");
    c.maxPatients = int(args.getInt("patients", c.maxPatients, 0, 100000));
    c.patientWindow = int(args.getInt("patient-window", c.patientWindow, 0, 100000));
    c.rotateEverySteps = args.getInt("rotate-every", c.rotateEverySteps, 1, 1L << 40);
    c.totalSteps = args.getInt("steps", c.totalSteps, 1, 1L << 40);
    c.numEnvs = int(args.getInt("envs", c.numEnvs, 1, 256));
    c.threads = int(args.getInt("threads", c.threads, 1, 64));
    c.crl.batchSize = int(args.getInt("batch", c.crl.batchSize, 2, 65536));
    c.crl.gamma = args.getDouble("gamma", c.crl.gamma);
    c.env.episodeLength = int(args.getInt("episode-length", c.env.episodeLength, 2, 100000));
    c.env.crossViewGoalShare = args.getDouble("cross-goals", c.env.crossViewGoalShare);
    c.env.randomGoalShare = args.getDouble("random-goals", c.env.randomGoalShare);
    c.env.randomStartShare = args.getDouble("random-starts", c.env.randomStartShare);
    if (args.has("extra-start-views")) c.env.extraStartViews = args.getList("extra-start-views");
    c.env.extraStartShare = args.getDouble("extra-start-share", c.env.extraStartShare);
    c.extraStartRampSteps = args.getInt("extra-start-ramp", c.extraStartRampSteps, 0, 1L << 40);
    c.crl.twinGoalShare = args.getDouble("twin-goals", c.crl.twinGoalShare);
    c.updatesPerStep = args.getDouble("updates-per-step", c.updatesPerStep);
    c.learningStarts = args.getInt("learning-starts", c.learningStarts, 0, 1L << 40);
    c.replayCapacity = size_t(args.getInt("replay", long(c.replayCapacity), 2, 1L << 32));
    c.logEverySteps = args.getInt("log-every", c.logEverySteps, 1, 1L << 40);
    c.checkpointEverySteps = args.getInt("checkpoint-every", c.checkpointEverySteps, 1, 1L << 40);
    c.device = args.get("device", c.device);
    c.seed = uint64_t(args.getInt("seed", long(c.seed), 0, 1L << 62));
    c.learnerThreads = int(args.getInt("learner-threads", c.learnerThreads, 1, 64));
    c.snapshotEverySteps = args.getInt("snapshot-every", c.snapshotEverySteps, 0, 1L << 40);
    c.snapshotFromSteps = args.getInt("snapshot-from", c.snapshotFromSteps, 0, 1L << 40);
    c.lrDecayFromSteps = args.getInt("lr-decay-from", c.lrDecayFromSteps, 0, 1L << 40);
    c.lrFinalFraction = args.getDouble("lr-final", c.lrFinalFraction);
    if (args.has("lr-final") && c.lrDecayFromSteps == 0)
        throw UsageError("--lr-final is the final fraction of a learning-rate decay: give --lr-decay-from S too");
}

int cmdTrain(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"preset", "view", "start-views", "cohort", "split", "patients", "steps", "envs", "threads", "batch", "gamma", "episode-length",
                                "cross-goals", "random-goals", "random-starts", "extra-start-views", "extra-start-share",
                                "extra-start-ramp", "twin-goals", "patient-window", "rotate-every", "updates-per-step", "learning-starts", "replay", "log-every", "checkpoint-every", "device",
                                "seed", "init", "out", "resume", "learner-threads", "snapshot-every", "snapshot-from", "world-size", "rank", "master",
                                "master-port-file", "dist-timeout", "lr-decay-from", "lr-final"},
                         {"help", "refill-replay"});
    if (args.has("help")) {
        std::cout << kTrainUsage;
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    std::signal(SIGINT, [](int) { g_stop = 1; });
    std::signal(SIGTERM, [](int) { g_stop = 1; });
    auto print = [](const std::string& line) { std::printf("%s\n", line.c_str()); std::fflush(stdout); };
    const rl::DistConfig dist = distConfigOf(args);
    if (args.has("resume")) {
        if (args.has("out")) throw UsageError("give either --out (new run) or --resume (continue a run)");
        if (args.has("init")) throw UsageError("--init starts a new run from a model's weights; it does not go with --resume");
        rl::Trainer t = rl::Trainer::resume(args.get("resume"), args.has("refill-replay"));
        t.setDistributed(dist);
        // A resumed run keeps its settings (DIR/config.json): the run options may be given
        // again (the command that started it, with --resume for --out) but not changed; only
        // the snapshots may.
        rl::TrainConfig asked = t.config();
        applyTrainOptions(args, asked);
        const std::string changed =
            describeDifferences(rl::TrainConfig::trainingPart(t.config().toJson()), rl::TrainConfig::trainingPart(asked.toJson()));
        if (!changed.empty()) {
            throw UsageError("--resume keeps the run's settings (" + args.get("resume") + "/config.json), and the options given would change " +
                             changed + "; only --snapshot-every, --snapshot-from, --lr-decay-from and --lr-final may change on --resume");
        }
        // Everything checked before anything is written: a refused resume leaves config.json as it was.
        try {
            asked.validate();
        } catch (const Error& e) {
            throw UsageError(e.what());
        }
        try {
            t.setLrDecay(asked.lrDecayFromSteps, asked.lrFinalFraction);  // refuses a decay that would have started
        } catch (const Error& e) {
            throw UsageError(args.get("resume") + ": " + e.what());
        }
        if (asked.snapshotEverySteps != t.config().snapshotEverySteps || asked.snapshotFromSteps != t.config().snapshotFromSteps)
            t.setSnapshots(asked.snapshotEverySteps, asked.snapshotFromSteps);
        if (dist.rank == 0) std::printf("resuming %s\n%s\n", args.get("resume").c_str(), ompWaitPolicyDescription().c_str());
        t.run([] { return g_stop != 0; }, print);
        return 0;
    }
    if (!args.has("out")) throw UsageError("train needs --out DIR (or --resume DIR)");
    if (args.has("refill-replay")) throw UsageError("--refill-replay goes with --resume DIR");
    rl::TrainConfig c;
    applyTrainOptions(args, c);
    if (!args.has("start-views") && c.cohort == "laa") {
        // Fine-tuning on the LAA cohort: the LAA view joins the standard start views.
        c.env.startViews.push_back("me_laa");
    }
    c.worldSize = dist.worldSize;
    try {
        c.validate();
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    rl::Trainer t(c, args.get("out"), args.get("init", ""));
    t.setDistributed(dist);
    if (dist.rank == 0)
        std::printf("training %s%s on %s/%s, %lld steps, %d environments -> %s\n", c.crl.preset.c_str(),
                c.view.empty() ? "" : (" for " + c.view).c_str(), c.cohort.c_str(), c.split.c_str(), (long long)c.totalSteps,
                c.numEnvs, args.get("out").c_str());
    if (dist.rank == 0) std::printf("%s\n", ompWaitPolicyDescription().c_str());
    std::fflush(stdout);
    t.run([] { return g_stop != 0; }, print);
    return 0;
}

// A goal-conditioned policy, with a warning on stderr for a model of another anatomy version.
rl::GoalPolicy loadGoalPolicy(const std::string& modelPath) {
    rl::GoalPolicy p = rl::loadGoalPolicy(modelPath);
    if (const std::string w = rl::anatomyMismatchWarning(p.extra, modelPath); !w.empty()) std::fprintf(stderr, "warning: %s\n", w.c_str());
    return p;
}

// The guidance the trainer uses by default for `policy`: its actor, its critic search and
// their hybrid (with `calibration`'s thresholds) on the calibration's patients, Patient goals
// and view to view, as trained (eval/guidance_choice.h).
// `episodes`: the episodes it ran (the unsure rule is fitted on the actor's view-to-view starts).
eval::GuidanceChoice chooseDefaultGuidance(const rl::GoalPolicy& policy, const eval::CalibrationConfig& c,
                                           const eval::GoalConfidence& calibration, int runs, int threads,
                                           const std::function<void(const std::string&)>& progress, eval::EvalResult* episodes) {
    eval::EvalConfig e;
    e.cohort = c.cohort;
    e.split = c.split;
    e.maxPatients = c.maxPatients;
    e.runs = runs;
    e.threads = threads;
    e.seed = c.seed;
    e.goalTypes = eval::guidanceChoiceGoalTypes();
    evaluateAsTrained(e, policy.extra, c.observationSize, policy.sim, true);
    const SharedModel model{policy.agent};
    const double near = eval::searchFromScore(eval::GuidanceMode::Hybrid, &calibration);
    eval::NamedPolicy actor = modelPolicy("actor", {{"", model}});
    readWithForecast(actor, model, e.env.actionScale);  // the unsure rule's data
    const eval::EvalResult r = eval::evaluate(e,
                                              {actor, modelPolicy("critic search", {{"", model}}, eval::GuidanceMode::Search),
                                               modelPolicy("hybrid", {{"", model}}, eval::GuidanceMode::Hybrid, near)},
                                              progress);
    eval::GuidanceChoice choice = eval::chooseGuidance(r, "actor", "critic search", "hybrid");
    if (episodes) *episodes = r;
    choice.cohort = e.cohort;
    choice.split = e.split;
    choice.runs = runs;
    choice.seed = e.seed;
    return choice;
}

// The trainer's unsure rule (eval/goal_confidence.h) fitted on the actor's view-to-view starts
// of `episodes` into `g`, with the forecast check's figures for goals with a pose; the starts
// also go to `csvPath` when given. Too few starts (or a policy that reaches all or none) keep
// the quantile rule, and say so.
void fitTrainerUnsureRule(const eval::EvalResult& episodes, eval::GoalConfidence& g, const std::string& csvPath) {
    std::vector<eval::UnsureSample> starts;
    // An episode is reached where the trainer's autopilot would have stopped: within the
    // success thresholds at some step (the raw episode may go on past the goal).
    std::string csv = "patient,start_view,view,reached_at_end,reached,goal_score,hold_score,actor_score,mean_score,forecast_score,"
                      "forecast_image_match,forecast_end_motion,forecast_reaches_goal,forecast_closest_mm,forecast_closest_deg\n";
    int poseFlagged[2] = {0, 0}, poseStarts[2] = {0, 0};  // [missed, reached]
    for (const auto& e : episodes.episodes) {
        if (e.policy != "actor" || e.goalType != "cross" || !e.startReading) continue;
        const bool reached = e.everReached();
        starts.push_back({*e.startReading, reached});
        const env::PolicyReading& x = *e.startReading;
        char row[512];
        std::snprintf(row, sizeof row, "%s,%s,%s,%d,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%d,%.3f,%.3f\n", e.patient.c_str(),
                      e.startView.c_str(), e.view.c_str(), int(e.reached), int(reached), x.goalScore, x.holdScore, x.actorScore, x.meanScore,
                      x.forecastScore, x.forecastImageMatch, x.forecastEndMotion, x.forecastReachesGoal ? int(*x.forecastReachesGoal) : -1,
                      x.forecastClosestMm, x.forecastClosestDeg);
        csv += row;
        if (x.forecastReachesGoal) ++poseStarts[reached], poseFlagged[reached] += !*x.forecastReachesGoal;
    }
    if (!csvPath.empty()) writeFileAtomic(csvPath, csv);
    std::vector<eval::UnsureRule> candidates;
    try {
        g.unsureRule = eval::fitUnsureRule(starts, &candidates);
    } catch (const Error& e) {
        std::printf("\nno unsure rule fitted (%s); the trainer calls scores below %.3f unsure\n", e.what(), g.unsureScore);
        return;
    }
    if (poseStarts[0] > 0 && poseStarts[1] > 0) {
        g.unsureRule->poseCheckReachedUnsureShare = double(poseFlagged[1]) / poseStarts[1];
        g.unsureRule->poseCheckMissedUnsureShare = double(poseFlagged[0]) / poseStarts[0];
    }
    std::printf("\nunsure rules compared on %zu view-to-view starts of the actor:\n", starts.size());
    for (const auto& r : candidates) std::printf("  %s\n", r.summary().c_str());
    std::printf("the trainer's unsure rule: %s\n", g.unsureRule->summary().c_str());
}

int cmdCalibrate(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"model", "out", "cohort", "split", "patients", "samples", "guidance-runs", "threads", "seed", "starts-csv"},
                         {"help"});
    if (args.has("help")) {
        std::cout << kCalibrateUsage;
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    if (!args.has("model")) throw UsageError("calibrate needs --model MODEL");
    eval::CalibrationConfig c;
    c.cohort = args.get("cohort", c.cohort);
    c.split = args.get("split", c.split);
    c.maxPatients = int(args.getInt("patients", c.maxPatients, 0, 100000));
    c.samplesPerGoal = int(args.getInt("samples", c.samplesPerGoal, 1, 100000));
    c.seed = uint64_t(args.getInt("seed", long(c.seed), 0, 1L << 62));
    const int guidanceRuns = int(args.getInt("guidance-runs", 1, 0, 1000));
    const int threads = int(args.getInt("threads", 2, 1, 64));
    try {
        c.validate();
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    const std::string modelPath = args.get("model"), out = args.get("out", modelPath);
    rl::GoalPolicy policy = loadGoalPolicy(modelPath);
    c.observationSize = policy.agent->config().observationSize;
    c.sim = policy.sim;
    auto progress = [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); };
    eval::GoalConfidence g = eval::calibrateGoalConfidence(
        c, [&](const cv::Mat& o, const cv::Mat& goal) { return policy.agent->guide(o.data, goal.data, true).goalScore; }, progress);
    Json extra = policy.extra;
    if (guidanceRuns > 0) {
        eval::EvalResult episodes;
        const eval::GuidanceChoice choice = chooseDefaultGuidance(policy, c, g, guidanceRuns, threads, progress, &episodes);
        std::printf("\ndefault guidance: %s\n\n%s", choice.summary().c_str(), choice.markdown().c_str());
        extra[eval::kDefaultGuidanceKey] = choice.toJson();
        // The unsure rule, fitted on where the trainer's view-to-view starts lead the actor.
        fitTrainerUnsureRule(episodes, g, args.get("starts-csv", ""));
    } else if (policy.extra.contains(eval::kGoalConfidenceKey)) {
        g.unsureRule = eval::GoalConfidence::fromJson(policy.extra.at(eval::kGoalConfidenceKey), modelPath + ": goal_confidence").unsureRule;
    }
    extra[eval::kGoalConfidenceKey] = g.toJson();
    std::printf("\n%s", g.markdown().c_str());
    policy.agent->saveModel(out, extra);
    std::printf("calibration written to %s\n", out.c_str());
    return 0;
}

int cmdNavigate(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"view", "goal", "model", "steps", "video", "fps"}),
                         {"help", "actor", "search", "hybrid", "exact-hint"});
    if (args.has("help")) {
        std::cout << withPatientOptions(kNavigateUsage);
        return 0;
    }
    if (!args.has("view") || !args.has("goal")) throw UsageError("navigate needs --view START and --goal GOAL");
    if (args.has("exact-hint") && (args.has("model") || args.has("actor") || args.has("search") || args.has("hybrid")))
        throw UsageError("--exact-hint needs no model (drop --model, --actor, --search and --hybrid)");
    if (int(args.has("actor")) + int(args.has("search")) + int(args.has("hybrid")) > 1)
        throw UsageError("give one of --actor, --search and --hybrid");
    const int steps = int(args.getInt("steps", 64, 1, 10000));
    const double fps = args.getDouble("fps", video::kDefaultFps);
    if (!(fps > 0 && fps <= 60)) throw UsageError("--fps must be in (0, 60]");
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    const std::string startId = catalogue.find(args.get("view")).id, goalId = catalogue.find(args.get("goal")).id;
    std::shared_ptr<rl::CrlAgent> agent;
    usim::SimulatorConfig sim;
    std::string guide = "exact hint";
    double searchFrom = 0;  // the goal score from which the guidance takes the search's move
    if (!args.has("exact-hint")) {
        const std::string modelPath = args.get("model", shippedModelPath(args.get("cohort", "default")));
        rl::GoalPolicy policy = loadGoalPolicy(modelPath);
        agent = policy.agent;
        sim = policy.sim;
        const std::optional<eval::GuidanceChoice> recorded = eval::recordedGuidance(policy.extra, modelPath);
        const eval::GuidanceMode mode = args.has("search")   ? eval::GuidanceMode::Search
                                        : args.has("actor")  ? eval::GuidanceMode::Actor
                                        : args.has("hybrid") ? eval::GuidanceMode::Hybrid
                                        : recorded           ? recorded->mode
                                                             : eval::GuidanceMode::Search;
        searchFrom = searchFromScoreOf(mode, policy.extra, modelPath, "--hybrid");
        guide = std::string("the policy's ") + eval::guidanceModeName(mode) + " (" + modelPath + ")";
    }
    const LoadedPatient lp = loadPatient(args);
    const env::PatientContextPtr ctx = env::buildContext(lp.patient, sim, {startId, goalId});
    for (const std::string& id : {startId, goalId})
        if (!ctx->viewStates.count(id))
            throw Error(id + " cannot be shown for patient " + lp.patient->id() + (ctx->viewProblems.count(id) ? " (" + ctx->viewProblems.at(id) + ")" : ""));
    const probe::ProbeState goal = ctx->viewStates.at(goalId);
    const probe::ImagePlane goalPlane = ctx->kinematics->forward(goal).plane;
    const int side = agent ? agent->config().observationSize : 0;
    const cv::Mat goalObs = agent ? ctx->simulator->renderBmode(goalPlane, side, side, 0) : cv::Mat();
    const probe::ActionScale step;
    training::Guide guideFn = [&](const probe::ProbeState& s) -> std::array<double, 5> {
        if (!agent) return training::exactHintAction(s, goal, step);
        const cv::Mat obs = ctx->simulator->renderBmode(ctx->kinematics->forward(s).plane, side, side, 0);
        return agent->guideHybrid(obs.data, goalObs.data, searchFrom).action;
    };
    const training::ExpertPath run = training::autopilotPath(*ctx->kinematics, ctx->limits, ctx->viewStates.at(startId), goal, guideFn, step, steps);
    std::vector<video::VideoFrame> frames;
    for (size_t i = 0; i < run.states.size(); ++i) {
        const probe::PoseError e = probe::poseError(ctx->kinematics->forward(run.states[i]).plane, goalPlane);
        char b[160];
        std::snprintf(b, sizeof b, "%s -> %s  step %zu  %.1f mm / %.1f deg to the goal%s", startId.c_str(), goalId.c_str(), i, e.positionMm,
                      e.angleDeg, probe::reached(e) ? "  reached" : "");
        frames.push_back({run.states[i], b});
    }
    const probe::PoseError e = run.finalError;
    const int taken = run.moves();
    const double pathMm = run.pathMm;
    std::printf("| patient | start | goal | guide | steps | reached | final error | tip path |\n|---|---|---|---|---|---|---|---|\n");
    std::printf("| %s | %s | %s | %s | %d | %s | %.1f mm / %.1f° | %.0f mm |\n", lp.patient->id().c_str(), startId.c_str(), goalId.c_str(),
                guide.c_str(), taken, probe::reached(e) ? "yes" : "no", e.positionMm, e.angleDeg, pathMm);
    if (args.has("video")) {
        const video::VideoResult v = video::writeNavigationVideo(args.get("video"), *ctx, *ctx, goal, goal, frames, fps);
        std::printf("video: %d frames at %g fps, %s -> %s\n", v.frames, fps, v.format.c_str(), v.path.c_str());
        if (v.path != args.get("video")) std::fprintf(stderr, "warning: MP4 is not available here (OpenCV without FFmpeg): wrote an animated PNG\n");
    }
    return 0;
}

int main(int argc, char** argv) {
    if (argc > 1) execWithPassiveOmpWait(argv, argv[1]);
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
        std::cout << kMainUsage;
        return args.empty() ? 2 : 0;
    }
    const std::map<std::string, std::pair<std::function<int(const std::vector<std::string>&)>, std::string>> commands = {
        {"simulate", {cmdSimulate, withPatientOptions(kSimulateUsage)}},
        {"plan", {cmdPlan, withPatientOptions(kPlanUsage)}},
        {"cohort", {cmdCohort, kCohortUsage}},
        {"train", {cmdTrain, kTrainUsage}},
        {"eval", {cmdEval, kEvalUsage}},
        {"average", {cmdAverage, kAverageUsage}},
        {"bench", {cmdBench, kBenchUsage}},
        {"navigate", {cmdNavigate, withPatientOptions(kNavigateUsage)}},
        {"calibrate", {cmdCalibrate, kCalibrateUsage}},
        {"goals", {app::cmdGoals, app::kGoalsUsage}},
        {"report", {app::cmdReport, app::kReportUsage}}};
    auto it = commands.find(args[0]);
    if (it == commands.end()) {
        std::cerr << "tee-cli: unknown command '" << args[0] << "'\n\n" << kMainUsage;
        return 2;
    }
    const std::vector<std::string> rest(args.begin() + 1, args.end());
    try {
        return it->second.first(rest);
    } catch (const UsageError& e) {
        std::cerr << "tee-cli " << args[0] << ": " << e.what() << "\n\n" << it->second.second;
        return 2;
    } catch (const Error& e) {
        std::cerr << "tee-cli: " << e.what() << "\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "tee-cli: unexpected error: " << e.what() << "\n";
        return 1;
    }
}
