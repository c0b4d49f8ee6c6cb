#include "rl/train_config.h"

#include "common/error.h"
#include "views/view_catalogue.h"

#include <algorithm>

namespace teesim::rl {

namespace {
constexpr double kMaxSteps = double(int64_t(1) << 40);  // beyond any run: a guard against typos
constexpr double kMaxPatients = 100000;
constexpr double kMaxThreads = 64;
constexpr double kMaxEnvs = 256;
} // namespace

const settings::Table<TrainConfig>& TrainConfig::fields() {
    using settings::atLeast, settings::between, settings::aboveUpTo, settings::any;
    using C = TrainConfig;
    static const settings::Table<C> table = {
        {"view", &C::view, any(), "", "the view a per-view baseline learns: me_4ch, me_2ch, me_lax or me_av_sax", "view", "NAME", ""},
        {"cohort", &C::cohort, any(), "", "default or laa", "cohort", "NAME"},
        {"split", &C::split, any(), "", "train, val or test", "split", "NAME"},
        {"max_patients", &C::maxPatients, between(0, kMaxPatients), "patients", "use the first N patients of the split", "patients", "N", "all"},
        {"patient_window", &C::patientWindow, between(0, kMaxPatients), "patients",
         "patients active at a time, rotating through all of them: one in, one out\n"
         "every --rotate-every steps (bounds the memory the built patients hold)",
         "patient-window", "N", "all"},
        {"rotate_every_steps", &C::rotateEverySteps, between(1, kMaxSteps), "steps", "environment steps between patient rotations",
         "rotate-every", "N"},
        {"total_steps", &C::totalSteps, between(1, kMaxSteps), "steps", "environment steps", "steps", "N"},
        {"num_envs", &C::numEnvs, between(1, kMaxEnvs), "", "parallel environments", "envs", "N"},
        {"threads", &C::threads, between(1, kMaxThreads), "threads", "environment worker threads", "threads", "N"},
        {"extra_start_ramp_steps", &C::extraStartRampSteps, between(0, kMaxSteps), "steps",
         "a near-to-far curriculum: that share grows linearly from 0 over the first\nS steps", "extra-start-ramp", "S",
         "0: the whole share from the start"},
        {"updates_per_step", &C::updatesPerStep, aboveUpTo(0, 16), "updates/step", "learner updates per environment step",
         "updates-per-step", "X"},
        {"learning_starts", &C::learningStarts, between(0, kMaxSteps), "steps", "random-action steps before learning",
         "learning-starts", "N"},
        {"replay_capacity", &C::replayCapacity, between(2, double(int64_t(1) << 32)), "steps", "replay capacity in steps", "replay", "N"},
        {"log_every_steps", &C::logEverySteps, between(1, kMaxSteps), "steps", "progress / metrics interval in steps", "log-every", "N"},
        {"checkpoint_every_steps", &C::checkpointEverySteps, between(1, kMaxSteps), "steps", "checkpoint interval in steps",
         "checkpoint-every", "N"},
        {"expert_share", &C::expertShare, between(0, 1), "",
         "share of the steps the simulator's expert drives (DAgger's mixing; every\n"
         "step is labelled with the expert's action for the imitation presets)",
         "expert-share", "X"},
        {"expert_share_until_steps", &C::expertShareUntilSteps, between(0, kMaxSteps), "steps",
         "that share falls linearly to 0 at step S", "expert-share-until", "S", "0: constant"},
        {"device", &C::device, any(), "", "cpu or cuda", "device", "NAME"},
        {"seed", &C::seed, between(0, double(int64_t(1) << 62)), "", "run seed", "seed", "N"},
        {"learner_threads", &C::learnerThreads, between(1, kMaxThreads), "threads", "libtorch threads of the learner",
         "learner-threads", "N"},
        {"snapshot_every_steps", &C::snapshotEverySteps, between(0, kMaxSteps), "steps",
         "also keep the policy every N steps (at the next episode boundary) as\n"
         "DIR/snapshots/model-<steps>.teemodel, for `tee-cli average`",
         "snapshot-every", "N", "0: none", true},
        {"snapshot_from_steps", &C::snapshotFromSteps, between(0, kMaxSteps), "steps",
         "the first snapshot at or after step S", "snapshot-from", "S", nullptr, true},
        {"lr_decay_from_steps", &C::lrDecayFromSteps, between(0, kMaxSteps), "steps",
         "from step S the critic's and actor's learning rates fall linearly to\n--lr-final times their value at --steps",
         "lr-decay-from", "S", "0: constant rates", true},
        {"lr_final_fraction", &C::lrFinalFraction, aboveUpTo(0, 1), "", "the rates' final fraction, in (0, 1]", "lr-final", "X", nullptr,
         true},
        {"anatomy_version", &C::anatomyVersion, atLeast(1), "", "the procedural anatomy the run trains on"},
        {"world_size", &C::worldSize, atLeast(1), "ranks", "data-parallel ranks the run was started with"},
    };
    return table;
}

namespace {
// The per-DOF arrays of a run config's "env" (five numbers each; an absent one keeps `out`).
template <class Fields>
void readDofFields(const Json& e, const char* key, Fields& out, const std::string& ctx) {
    if (!e.contains(key)) return;
    const auto v = requireField<std::vector<double>>(e, key, ctx);
    if (v.size() != probe::kDof) throwFieldError(ctx, key, "must have 5 entries");
    for (int d = 0; d < probe::kDof; ++d) out[d] = v[size_t(d)];
}

// The cross-field rules the tables' ranges do not say.
void checkViewLists(const TrainConfig& c, bool perView) {
    auto bad = [](const std::string& f, const std::string& why) { throw Error("TrainConfig: field '" + f + "' " + why); };
    auto checkViews = [&](const std::vector<std::string>& list, const char* field) {
        for (const auto& v : list) {
            std::string id;
            try {
                id = views::ViewCatalogue::defaultCatalogue().find(v).id;
            } catch (const Error& e) {
                throw Error(std::string("TrainConfig: field '") + field + "': " + e.what());
            }
            if (id != v) bad(field, "names '" + v + "': use view ids such as me_4ch");
            if (v == "me_5ch") bad(field, "must not include me_5ch (held out of training: the unseen-view test)");
        }
    };
    checkViews(c.env.startViews, "env.start_views");
    checkViews(c.env.extraStartViews, "env.extra_start_views");
    if (perView && !c.env.extraStartViews.empty())
        bad("env.extra_start_views", "is for goal-conditioned runs; a per-view baseline starts around its view");
    if (c.extraStartRampSteps > 0 && c.env.extraStartViews.empty()) bad("extra_start_ramp_steps", "must be 0 without extra start views");
}
} // namespace

void TrainConfig::validate() const {
    crl.validate();
    settings::validate(*this, fields(), "TrainConfig");
    env::EnvConfig e = env;
    e.observationSize = crl.observationSize;
    e.validate("TrainConfig: env");
    sim.validate();
    auto bad = [](const std::string& f, const std::string& why) { throw Error("TrainConfig: field '" + f + "' " + why); };
    if (env.episodeLength < 2) bad("env.episode_length", "must be at least 2 in training (a goal lies after the start)");
    if (replayCapacity < size_t(2 * env.episodeLength)) bad("replay_capacity", "must hold at least two episodes");
    if (lrDecayFromSteps > 0 && lrDecayFromSteps >= totalSteps) bad("lr_decay_from_steps", "must be 0 (no decay) or below total_steps");
    if (crl.patientsPerBatch > 0 && patientWindow > 0 && patientWindow < crl.patientsPerBatch)
        bad("patient_window", "must be at least the agent's patients_per_batch");
    if (crl.patientsPerBatch > 0 && maxPatients > 0 && maxPatients < crl.patientsPerBatch)
        bad("max_patients", "must be at least the agent's patients_per_batch");
    const bool perView = agentFamily(crl.preset) != "crl";
    if (perView && (expertShare > 0 || env.horizonFactor > 0 || env.templateGoalShare > 0))
        bad(expertShare > 0 ? "expert_share" : env.horizonFactor > 0 ? "env.horizon_factor" : "env.template_goal_share",
            "is for goal-conditioned runs; a per-view baseline learns from its own reward");
    if (perView && view.empty()) bad("view", "must name the view a per-view baseline learns (e.g. me_4ch)");
    if (!perView && !view.empty()) bad("view", "is for the per-view baselines; CRL is goal-conditioned");
    checkViewLists(*this, perView);
}

Json TrainConfig::toJson() const {
    Json e = Json::object();
    settings::write(env, env::EnvConfig::fields(), e);
    e["start_perturbation"] = env.startPerturbation.toArray();
    e["goal_perturbation"] = env.goalPerturbation.toArray();
    e["action_scale"] = env.actionScale.toArray();
    Json j = {{"crl", crl.toJson()}, {"env", e}, {"simulator", sim.toJson()}};
    settings::write(*this, fields(), j);
    return j;
}

TrainConfig TrainConfig::fromJson(const Json& j, const std::string& ctx) {
    TrainConfig c;
    c.crl = AgentConfig::fromJson(requireField<Json>(j, "crl", ctx), ctx + ": crl");
    const Json e = requireField<Json>(j, "env", ctx);
    settings::read(c.env, env::EnvConfig::fields(), e, ctx + ": env");
    readDofFields(e, "start_perturbation", c.env.startPerturbation, ctx);
    readDofFields(e, "goal_perturbation", c.env.goalPerturbation, ctx);
    readDofFields(e, "action_scale", c.env.actionScale, ctx);
    c.sim = j.contains("simulator") ? usim::SimulatorConfig::fromJson(j["simulator"], ctx + ": simulator")
                                    : usim::SimulatorConfig::legacy();
    c.anatomyVersion = 1;  // run configs written before the record
    settings::read(c, fields(), j, ctx);
    try {
        c.validate();
    } catch (const Error& err) {
        throw Error(ctx + ": " + err.what());
    }
    return c;
}

double TrainConfig::extraStartShareAt(int64_t runSteps) const {
    if (extraStartRampSteps <= 0) return env.extraStartShare;
    return env.extraStartShare * std::clamp(double(runSteps) / double(extraStartRampSteps), 0.0, 1.0);
}

double TrainConfig::expertShareAt(int64_t runSteps) const {
    if (expertShareUntilSteps <= 0) return expertShare;
    return expertShare * std::max(0.0, 1.0 - double(runSteps) / double(expertShareUntilSteps));
}

double TrainConfig::lrScaleAt(int64_t runSteps) const {
    if (lrDecayFromSteps <= 0 || runSteps <= lrDecayFromSteps) return 1.0;
    const double f = std::min(1.0, double(runSteps - lrDecayFromSteps) / double(totalSteps - lrDecayFromSteps));
    return 1.0 - f * (1.0 - lrFinalFraction);
}

Json TrainConfig::trainingPart(Json recorded) {
    if (recorded.is_object())
        for (const std::string& key : settings::resumableKeys(fields())) recorded.erase(key);
    return recorded;
}

} // namespace teesim::rl
