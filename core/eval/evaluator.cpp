#include "eval/evaluator.h"

#include "anatomy/phantom_generator.h"

#include "common/atomic_file.h"
#include "common/digest.h"
#include "probe/expert.h"
#include "common/error.h"
#include "common/json_diff.h"
#include "common/thread_pool.h"
#include "eval/goal_confidence.h"
#include "curriculum/custom_goals.h"
#include "probe/probe_state.h"
#include "views/view_catalogue.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <stdexcept>
#include <unistd.h>

namespace teesim::eval {

namespace fs = std::filesystem;

const std::vector<std::string>& goalTypeNames() {
    static const std::vector<std::string> names = {"patient", "5ch", "template", "laa", "cross", "bookmarks", "random", "custom"};
    return names;
}

std::string goalTypeList() {
    const auto& names = goalTypeNames();
    std::string out;
    for (size_t i = 0; i < names.size(); ++i) out += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + names[i];
    return out;
}

const char* meterName(MeterReading m) {
    switch (m) {
    case MeterReading::Far: return "far";
    case MeterReading::Closer: return "closer";
    case MeterReading::AtGoal: return "at the goal";
    case MeterReading::Unsure: return "unsure";
    default: return "";
    }
}

bool betweenGroups(const std::string& startView, const std::string& goalView) {
    // By view id, looked up once (the tables ask for every record).
    static const std::map<std::string, std::string> groupOf = [] {
        std::map<std::string, std::string> m;
        for (const auto& v : views::ViewCatalogue::defaultCatalogue().views()) m[v.id] = v.group;
        return m;
    }();
    const auto a = groupOf.find(startView), b = groupOf.find(goalView);
    if (a == groupOf.end() || b == groupOf.end())
        throw Error("betweenGroups: unknown view '" + (a == groupOf.end() ? startView : goalView) + "'");
    return a->second != b->second;
}

bool heldTheTaughtWay(const probe::ProbeState& final, const probe::ProbeState& goal) {
    return std::abs(final.omniplaneDeg - goal.omniplaneDeg) <= kTaughtOmniplaneDeg &&
           std::abs(final.anteflexDeg - goal.anteflexDeg) <= kTaughtFlexDeg && std::abs(final.lateralFlexDeg - goal.lateralFlexDeg) <= kTaughtFlexDeg;
}

NamedPolicy stayStillPolicy() {
    return {"stay still", [](uint64_t, const std::string&) { return PolicyFn([](const cv::Mat&, const cv::Mat&) { return probe::DofVector{}; }); },
            /*blind=*/true, {}};
}

NamedPolicy randomPolicy() {
    return {"random", [](uint64_t seed, const std::string&) {
                auto rng = std::make_shared<Rng>(seed);
                return PolicyFn([rng](const cv::Mat&, const cv::Mat&) {
                    probe::DofVector a;
                    for (auto& x : a) x = rng->uniform(-1, 1);
                    return a;
                });
            },
            /*blind=*/true, {}};
}

NamedPolicy expertPolicy(const probe::ActionScale& step) {
    NamedPolicy p{"expert (exact hint)", [](uint64_t, const std::string&) { return PolicyFn([](const cv::Mat&, const cv::Mat&) { return std::array<double, probe::kDof>{}; }); },
                  /*blind=*/true, {}};
    p.withPose = [step](const probe::ProbeState& s, const probe::ProbeState& goal) { return probe::expertAction(s, goal, step); };
    return p;
}

namespace {

constexpr uint64_t kPhaseSeedSalt = 0x50686173655365edull;  // the episodes' random cardiac phases

// One episode of the list, identical for every policy.
struct Job {
    std::string goalType, view, patient;
    int run;
    env::EpisodeSpec spec;
};

// Template goal images: the template patient's views, rendered once. The template is never
// one of the evaluated patients (it leaves `ids`).
std::map<std::string, cv::Mat> renderTemplateImages(const EvalConfig& config, const anatomy::Cohort& cohort,
                                                    const std::shared_ptr<const env::PatientBank>& bank, std::vector<std::string>& ids) {
    std::map<std::string, cv::Mat> templateImages;
    if (!std::count(config.goalTypes.begin(), config.goalTypes.end(), "template")) return templateImages;
    std::string tid = config.templatePatient;
    if (tid.empty())
        for (anatomy::Split s : {anatomy::Split::Validation, anatomy::Split::Train, anatomy::Split::Test})
            for (const auto& e : cohort.split(s))
                if (tid.empty() && std::find(ids.begin(), ids.end(), e.id) == ids.end()) tid = e.id;
    if (tid.empty()) throw Error("no template patient outside the evaluated ones");
    cohort.entry(tid);
    ids.erase(std::remove(ids.begin(), ids.end(), tid), ids.end());
    if (ids.empty()) throw Error("the only evaluated patient is the template patient");
    env::NavigationEnv tmpl(bank, {tid}, config.env, config.seed);
    for (const char* v : {"me_2ch", "me_4ch"}) {
        const auto ctx = bank->get(tid);
        tmpl.reset({tid, v, ctx->viewStates.at(v), ctx->viewStates.at(v), {}});
        templateImages[v] = tmpl.goalImage().clone();
    }
    return templateImages;
}

// The split's episodes: per patient, per goal type, `runs` each (ordered by patient).
// Random reachable goals: a start around one of the cross views, the goal a random pose of the
// box the library's views span (as the training's random goals), the episode as long as the
// expert needs plus half again.
void addRandomGoalJobs(const EvalConfig& config, const env::PatientContext& ctx, const std::string& pid, Rng& rng, std::vector<Job>& jobs) {
    std::vector<std::string> starts, library;
    for (const auto& v : config.crossViews)
        if (ctx.viewStates.count(v)) starts.push_back(v);
    for (const auto& v : views::ViewCatalogue::defaultCatalogue().views()) library.push_back(v.id);
    if (starts.empty()) return;
    for (int r = 0; r < config.runs; ++r) {
        env::EpisodeSpec spec;
        spec.patientId = pid;
        spec.startView = starts[rng.below(starts.size())];
        spec.start = env::perturb(ctx.viewStates.at(spec.startView), config.env.startPerturbation, ctx.limits, rng);
        spec.goal = env::randomReachable(ctx, library, config.env.startPerturbation, rng);
        jobs.push_back({"random", "random pose", pid, r, spec});
    }
}

void addSplitJobs(const EvalConfig& config, const std::shared_ptr<const env::PatientBank>& bank, const std::vector<std::string>& ids,
                  const std::map<std::string, cv::Mat>& templateImages, Rng& rng, std::vector<Job>& jobs) {
    for (const auto& pid : ids) {
        const auto ctx = bank->get(pid);
        for (const auto& type : config.goalTypes) {
            if (type == "custom") continue;
            if (type == "cross") {
                // Every ordered pair of distinct views: start near one, the goal is the other's pose.
                std::vector<std::string> goals = config.crossViews;
                goals.insert(goals.end(), config.crossGoalOnly.begin(), config.crossGoalOnly.end());
                for (const auto& from : config.crossViews)
                    for (const auto& to : goals) {
                        if (from == to || !ctx->viewStates.count(from) || !ctx->viewStates.count(to)) continue;
                        for (int r = 0; r < config.runs; ++r) {
                            env::EpisodeSpec spec;
                            spec.patientId = pid;
                            spec.startView = from;
                            spec.goal = ctx->viewStates.at(to);
                            spec.start = env::perturb(ctx->viewStates.at(from), config.crossStartPerturbation, ctx->limits, rng);
                            jobs.push_back({type, to, pid, r, spec});
                        }
                    }
                continue;
            }
            if (type == "random") {
                addRandomGoalJobs(config, *ctx, pid, rng, jobs);
                continue;
            }
            std::vector<std::string> goalViews;
            if (type == "patient") goalViews = {"me_4ch", "me_2ch", "me_lax", "me_av_sax"};
            if (type == "bookmarks")
                for (const auto& v : views::ViewCatalogue::defaultCatalogue().views())
                    if (ctx->viewStates.count(v.id)) goalViews.push_back(v.id);
            if (type == "5ch") goalViews = {"me_5ch"};
            if (type == "template") goalViews = {"me_2ch", "me_4ch"};
            if (type == "laa") goalViews = {"me_laa"};
            for (const auto& view : goalViews)
                for (int r = 0; r < config.runs; ++r) {
                    // A random start around the goal view (the training start distribution).
                    env::EpisodeSpec spec;
                    spec.patientId = pid;
                    spec.startView = view;
                    spec.goal = ctx->viewStates.at(view);
                    spec.start = env::perturb(spec.goal, config.env.startPerturbation, ctx->limits, rng);
                    if (type == "template") spec.goalImageOverride = templateImages.at(view);
                    jobs.push_back({type, view, pid, r, spec});
                }
        }
    }
}

// Custom goals: each on its own patient (any split), starts around the saved pose; goals
// without a pose or on another cohort are listed in `skipped`.
void addCustomJobs(const EvalConfig& config, const std::shared_ptr<const env::PatientBank>& bank, const curriculum::CustomGoals& goals,
                   Rng& rng, std::vector<Job>& jobs, std::vector<std::string>& skipped) {
    int measurable = 0;
    for (const auto& g : goals.goals) {
        if (!g.hasPose()) {
            skipped.push_back(g.name);
            continue;
        }
        if (g.cohort != config.cohort) {
            skipped.push_back(g.name + " (cohort " + g.cohort + ")");
            continue;
        }
        ++measurable;
        const auto ctx = bank->get(g.patient);
        for (int r = 0; r < config.runs; ++r) {
            env::EpisodeSpec spec;
            spec.patientId = g.patient;
            spec.startView = g.name;
            spec.goal = ctx->limits.clamp(*g.pose);
            spec.start = env::perturb(spec.goal, config.env.startPerturbation, ctx->limits, rng);
            // A bookmark at a library view is tabled with the others at that view; the goal's
            // name stays in the episode's start view.
            jobs.push_back({"custom", g.view.empty() ? g.name : g.view, g.patient, r, spec});
        }
    }
    if (measurable == 0)
        throw Error(config.goalFile + ": no goal with a pose on the " + config.cohort +
                    " cohort's patients to evaluate (image-only goals have no ground truth)");
}

// Random cardiac phases (EnvConfig::cardiacPhase "episode" or "step"): each episode's observation
// and goal phases, drawn in list order from their own stream (the episodes' poses stay as a
// still heart's). A set phase is the environment's to resolve per patient (end-systole's varies).
void drawPhases(const env::EnvConfig& env, uint64_t seed, std::vector<Job>& jobs) {
    if (env.cardiacPhase != "episode" && env.cardiacPhase != "step") return;
    Rng rng(seed ^ kPhaseSeedSalt);
    for (Job& j : jobs) {
        j.spec.phase = rng.uniform();
        j.spec.goalPhase = rng.uniform();
    }
}

// The evaluation's identity in a journal: everything that decides its episodes and their
// outcomes, with a digest of the episode list itself (patients, goals, start and goal poses).
Json journalIdentity(const EvalConfig& c, const std::vector<NamedPolicy>& policies, const std::vector<Job>& jobs, const Json& caller) {
    std::vector<std::string> names;
    for (const auto& p : policies) names.push_back(p.name);
    Digest digest;
    for (const Job& j : jobs) {
        for (const std::string* s : {&j.goalType, &j.view, &j.patient, &j.spec.startView}) digest.add(*s);
        digest.add(&j.run, sizeof j.run);
        for (const auto& pose : {j.spec.start.toArray(), j.spec.goal.toArray()}) digest.add(pose.data(), sizeof(double) * pose.size());
        if (j.spec.phase >= 0 || j.spec.goalPhase >= 0)  // a beating heart's episodes (still ones digest as before)
            for (const double* p : {&j.spec.phase, &j.spec.goalPhase}) digest.add(p, sizeof *p);
    }
    const env::EnvConfig& e = c.env;
    Json id = Json::object();
    settings::write(c, EvalConfig::fields(), id);
    for (const std::string& key : settings::resumableKeys(EvalConfig::fields())) id.erase(key);
    id.update(Json{{"cross_start_perturbation", c.crossStartPerturbation.toArray()},
            {"env", {{"observation_size", e.observationSize}, {"episode_length", e.episodeLength},
                     {"start_perturbation", e.startPerturbation.toArray()}, {"action_scale", e.actionScale.toArray()},
                     {"success_position_mm", e.successPositionMm}, {"success_angle_deg", e.successAngleDeg}}},
            {"simulator", c.sim.toJson()}, {"anatomy_version", anatomy::kAnatomyVersion}, {"policies", names},
            {"episodes", jobs.size()},
            {"episode_digest", digest.hex()}, {"caller", caller}});
    if (e.heartBeats()) id["env"].update(Json{{"cardiac_phase", e.cardiacPhase}, {"heart_keyframes", e.heartKeyframes}});
    // Which policies read their meter (only when one does: journals from before meters resume).
    if (std::any_of(policies.begin(), policies.end(), [](const NamedPolicy& p) { return bool(p.meter); })) {
        std::vector<bool> meters;
        for (const auto& p : policies) meters.push_back(bool(p.meter));
        id["meters"] = meters;
    }
    return id;
}

// An evaluation's journal (EvalJournal): a header line, then a line per finished chunk with
// its episodes' outcomes, job-major ([final mm, final deg, start mm, start deg, reached,
// start meter, end meter] or null where the policy ran none; the meters as MeterReading
// codes, -1 without a meter). Safe against kills (a torn last line is cut off), not
// against power loss: lines are appended without fsync.
class Journal {
public:
    Journal(std::string path, Json identity) : m_path(std::move(path)), m_identity(std::move(identity)) {}

    // A new journal: the header alone.
    void start() const {
        writeFileAtomic(m_path, Json{{"format", kJournalFormat}, {"version", kJournalVersion}, {"identity", m_identity}}.dump() + "\n");
    }

    // Reads a journal of this evaluation: `chunk(c0, episodes)` for each finished chunk. A
    // torn last line (a kill mid-append) is cut off; another evaluation's journal is refused.
    void resume(const std::function<void(size_t, const Json&)>& chunk) const {
        std::ifstream in(m_path, std::ios::binary);
        const std::string text((std::istreambuf_iterator<char>(in)), {});
        size_t end = text.find('\n');
        Json header;
        try {
            if (end == std::string::npos) throw Error("no header line");
            header = Json::parse(text.substr(0, end));
            requireFormatAndVersion(header, kJournalFormat, kJournalVersion, "evaluation journal", m_path);
        } catch (const std::exception& e) {
            throw Error(m_path + ": not an evaluation journal (" + e.what() + ")");
        }
        if (const std::string diff = describeDifferences(header.value("identity", Json::object()), m_identity); !diff.empty()) {
            throw JournalMismatchError(m_path + ": the journal of another evaluation (" + diff +
                                       "); evaluate without --resume to start a new one");
        }
        size_t kept = end + 1;
        for (size_t at = kept; at < text.size();) {
            const size_t nl = text.find('\n', at);
            if (nl == std::string::npos) break;  // torn: written again
            Json line;
            try {
                line = Json::parse(text.substr(at, nl - at));
                chunk(line.at("chunk").get<size_t>(), line.at("episodes"));
            } catch (const Error&) {
                throw;
            } catch (const std::exception& e) {
                throw Error(m_path + ": line " + std::to_string(std::count(text.begin(), text.begin() + long(at), '\n') + 1) +
                            " is not a chunk of episodes (" + e.what() + ")");
            }
            kept = at = nl + 1;
        }
        if (kept < text.size()) fs::resize_file(m_path, kept);
    }

    void append(size_t c0, const Json& episodes) const {
        const std::string line = Json{{"chunk", c0}, {"episodes", episodes}}.dump() + "\n";
        const int fd = ::open(m_path.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC);
        if (fd < 0) throw Error(m_path + ": cannot append to the evaluation journal (" + std::strerror(errno) + ")");
        const ssize_t n = ::write(fd, line.data(), line.size());
        const int err = errno;
        ::close(fd);
        if (n != ssize_t(line.size())) throw Error(m_path + ": cannot append to the evaluation journal (" + std::strerror(err) + ")");
    }

private:
    std::string m_path;
    Json m_identity;
};

// Runs every policy on the episodes; records[j * policies + p] is job j's episode under
// policy p, ran[] says which exist (a per-view policy without a model for a view has none).
class EpisodeRunner {
public:
    EpisodeRunner(const EvalConfig& config, const std::vector<NamedPolicy>& policies, std::shared_ptr<const env::PatientBank> bank,
                  const std::vector<Job>& jobs)
        : records(jobs.size() * policies.size()), ran(jobs.size() * policies.size(), 0), C(config), P(policies),
          bank(std::move(bank)), jobs(jobs), pool(std::max(0, config.threads - 1)) {}

    // Takes the chunks a resumed journal holds and records every chunk that finishes in it.
    void keepJournal(const Journal& log, bool resume, const std::function<void(const std::string&)>& progress) {
        journal = &log;
        done.assign((jobs.size() + kChunk - 1) / kChunk, 0);
        if (!resume) return log.start();
        size_t taken = 0;
        log.resume([&](size_t c0, const Json& episodes) {
            const size_t c1 = std::min(jobs.size(), c0 + kChunk);
            if (c0 % kChunk || c0 >= jobs.size() || episodes.size() != (c1 - c0) * P.size())
                throw std::runtime_error("chunk " + std::to_string(c0) + " does not fit this evaluation's episodes");
            for (size_t j = c0, k = 0; j < c1; ++j)
                for (size_t p = 0; p < P.size(); ++p, ++k) {
                    const Json& e = episodes[k];
                    if (e.is_null()) continue;
                    EpisodeRecord& r = records[j * P.size() + p];
                    r = recordOf(p, j, e.at(0), e.at(1), e.at(2), e.at(3), e.at(4).get<bool>());
                    if (e.size() > 5) {  // journals written before meters have five fields
                        r.startMeter = meterOfCode(e.at(5).get<int>());
                        r.endMeter = meterOfCode(e.at(6).get<int>());
                    }
                    if (e.size() > 7) r.firstReachedStep = e.at(7).get<int>();
                    if (e.size() > 8 && !e.at(8).is_null()) r.startReading = readingOfJson(e.at(8));
                    if (e.size() > 9) r.taughtWay = e.at(9).get<bool>();
                    ran[j * P.size() + p] = 1;
                }
            done[c0 / kChunk] = 1;
            taken += c1 - c0;
        });
        if (progress) progress("resumed " + std::to_string(taken) + " of " + std::to_string(jobs.size()) + " episodes from the journal");
    }

    // Chunks of consecutive jobs, every policy on each chunk in turn: a patient is built once
    // for all of them (jobs are ordered by patient; the bank keeps the few patients in flight).
    void run(const std::function<void(const std::string&)>& progress) {
        const size_t every = std::max<size_t>(1, jobs.size() / 20);
        size_t reported = 0;
        for (size_t c0 = 0; c0 < jobs.size(); c0 += kChunk) {
            const size_t c1 = std::min(jobs.size(), c0 + kChunk);
            if (journal && done[c0 / kChunk]) continue;
            for (size_t p = 0; p < P.size(); ++p) {
                if (P[p].batch && !P[p].makeWithState)
                    runLockstep(p, c0, c1);
                else
                    pool.parallelFor(int(c1 - c0), [&](int i) { runEpisode(p, c0 + size_t(i)); });
            }
            if (journal) journal->append(c0, chunkEpisodes(c0, c1));
            if (progress && (c1 / every > reported / every || c1 == jobs.size())) {
                reported = c1;
                progress("episodes " + std::to_string(c1) + "/" + std::to_string(jobs.size()) + " (each for " + std::to_string(P.size()) +
                         " policies)");
            }
        }
    }

    std::vector<EpisodeRecord> records;
    std::vector<char> ran;

private:
    static constexpr size_t kChunk = size_t(kLockstepEpisodes);

    Json chunkEpisodes(size_t c0, size_t c1) const {
        Json out = Json::array();
        for (size_t j = c0; j < c1; ++j)
            for (size_t p = 0; p < P.size(); ++p) {
                const EpisodeRecord& r = records[j * P.size() + p];
                if (!ran[j * P.size() + p]) {
                    out.push_back(Json());
                    continue;
                }
                Json e = Json::array({r.positionMm, r.angleDeg, r.startPositionMm, r.startAngleDeg, r.reached, int(r.startMeter), int(r.endMeter),
                                      r.firstReachedStep});
                e.push_back(r.startReading ? readingToJson(*r.startReading) : Json());
                e.push_back(r.taughtWay.value_or(false));
                out.push_back(e);
            }
        return out;
    }

    std::unique_ptr<env::NavigationEnv> environment(size_t p, size_t j) const {
        const Job& job = jobs[j];
        env::EnvConfig ec = C.env;
        if (job.goalType == "cross") ec.episodeLength = C.crossSteps;
        if (job.goalType == "random" || (job.goalType == "cross" && betweenGroups(job.spec.startView, job.view))) {
            // Between groups and to random poses: as many steps as the expert needs plus half again.
            ec.episodeLength = 1;
            ec.horizonFactor = kBetweenGroupsHorizon;
        }
        auto e = std::make_unique<env::NavigationEnv>(bank, std::vector<std::string>{job.patient}, ec, C.seed + uint64_t(j));
        e->setRendering(!P[p].blind);
        return e;
    }
    // Policy p's record of job j with its final and start errors.
    EpisodeRecord recordOf(size_t p, size_t j, double positionMm, double angleDeg, double startPositionMm, double startAngleDeg,
                           bool reached) const {
        const Job& job = jobs[j];
        return {P[p].name, job.goalType, job.view, job.patient, job.spec.startView, job.run,
                positionMm, angleDeg, startPositionMm, startAngleDeg, reached};
    }
    static MeterReading meterOfCode(int code) {
        if (code < int(MeterReading::None) || code > int(MeterReading::Unsure)) throw std::runtime_error("meter code " + std::to_string(code));
        return MeterReading(code);
    }
    MeterReading meterOf(size_t p, const env::StepResult& r, const cv::Mat& goal) const {
        return P[p].meter ? P[p].meter(r.observation.image, goal) : MeterReading::None;
    }
    // A reading in the journal: [action x5, searched, goal, hold, actor, mean score].
    static Json readingToJson(const PolicyReading& r) {
        Json a = Json::array();
        for (double v : r.action) a.push_back(v);
        a.push_back(r.searched);
        for (double v : {r.goalScore, r.holdScore, r.actorScore, r.meanScore}) a.push_back(v);
        return a;
    }
    static PolicyReading readingOfJson(const Json& a) {
        if (!a.is_array() || a.size() != 10) throw std::runtime_error("a start reading must have 10 fields");
        PolicyReading r;
        for (size_t d = 0; d < size_t(probe::kDof); ++d) r.action[d] = a.at(d).get<double>();
        r.searched = a.at(5).get<bool>();
        r.goalScore = a.at(6).get<double>(), r.holdScore = a.at(7).get<double>();
        r.actorScore = a.at(8).get<double>(), r.meanScore = a.at(9).get<double>();
        return r;
    }
    EpisodeRecord started(size_t p, size_t j, const env::NavigationEnv& e, const env::StepResult& r) const {
        const cv::Mat& goal = e.goalImage();
        EpisodeRecord rec = recordOf(p, j, 0, 0, r.error.positionMm, r.error.angleDeg, false);
        rec.startMeter = meterOf(p, r, goal);
        if (P[p].read) rec.startReading = P[p].read(e.context(), r.observation.state, e.goalPlane(), r.observation.image, goal);
        if (r.reached) rec.firstReachedStep = 0;
        return rec;
    }
    static void noteReached(EpisodeRecord& rec, const env::StepResult& r) {
        if (r.reached && rec.firstReachedStep < 0) rec.firstReachedStep = r.step;
    }
    void finish(size_t p, size_t j, EpisodeRecord rec, const env::StepResult& r, const cv::Mat& goal) {
        rec.positionMm = r.error.positionMm;
        rec.angleDeg = r.error.angleDeg;
        rec.reached = r.reached;
        rec.taughtWay = heldTheTaughtWay(r.observation.state, jobs[j].spec.goal);
        rec.endMeter = meterOf(p, r, goal);
        records[j * P.size() + p] = rec;
        ran[j * P.size() + p] = 1;
    }
    PolicyFn instance(size_t p, size_t j) const { return P[p].make(C.seed * 31 + uint64_t(j), jobs[j].view); }

    void runEpisode(size_t p, size_t j) {
        PolicyFn act = instance(p, j);
        if (!act) return;
        auto e = environment(p, j);
        env::StepResult r = e->reset(jobs[j].spec);
        EpisodeRecord rec = started(p, j, *e, r);
        const NamedPolicy::StatePolicyFn withState = P[p].makeWithState ? P[p].makeWithState(C.seed * 31 + uint64_t(j), jobs[j].view) : nullptr;
        while (!r.truncated && !(P[p].stopAtGoal && r.reached)) {
            r = e->step(P[p].withPose ? P[p].withPose(r.observation.state, jobs[j].spec.goal)
                        : withState   ? withState(e->context(), r.observation.state, e->goalPlane(), r.observation.image, e->goalImage())
                                      : act(r.observation.image, e->goalImage()));
            noteReached(rec, r);
        }
        finish(p, j, rec, r, e->goalImage());
    }

    // The chunk's episodes side by side: each step renders them on the worker threads, then
    // one policy call acts for all that are still running.
    void runLockstep(size_t p, size_t c0, size_t c1) {
        std::vector<size_t> js;
        for (size_t j = c0; j < c1; ++j)
            if (instance(p, j)) js.push_back(j);
        const size_t n = js.size();
        std::vector<std::unique_ptr<env::NavigationEnv>> envs(n);
        std::vector<env::StepResult> res(n);
        std::vector<EpisodeRecord> recs(n);
        std::vector<probe::DofVector> actions(n);
        pool.parallelFor(int(n), [&](int i) {
            envs[size_t(i)] = environment(p, js[size_t(i)]);
            res[size_t(i)] = envs[size_t(i)]->reset(jobs[js[size_t(i)]].spec);
            recs[size_t(i)] = started(p, js[size_t(i)], *envs[size_t(i)], res[size_t(i)]);
        });
        auto ended = [&](size_t i) { return res[i].truncated || (P[p].stopAtGoal && res[i].reached); };
        std::vector<size_t> live;
        for (size_t i = 0; i < n; ++i)
            if (!ended(i)) live.push_back(i);
        while (!live.empty()) {
            std::vector<std::string> views;
            std::vector<cv::Mat> obs, goals;
            for (size_t i : live) {
                views.push_back(jobs[js[i]].view);
                obs.push_back(res[i].observation.image);
                goals.push_back(envs[i]->goalImage());
            }
            const std::vector<probe::DofVector> a = P[p].batch(views, obs, goals);
            if (a.size() != live.size())
                throw Error("policy '" + P[p].name + "' returned " + std::to_string(a.size()) + " actions for " +
                            std::to_string(live.size()) + " episodes");
            for (size_t k = 0; k < live.size(); ++k) actions[live[k]] = a[k];
            pool.parallelFor(int(live.size()), [&](int k) {
                const size_t i = live[size_t(k)];
                res[i] = envs[i]->step(actions[i]);
                noteReached(recs[i], res[i]);
            });
            live.erase(std::remove_if(live.begin(), live.end(), ended), live.end());
        }
        for (size_t i = 0; i < n; ++i) finish(p, js[i], recs[i], res[i], envs[i]->goalImage());
    }

    const EvalConfig& C;
    const std::vector<NamedPolicy>& P;
    std::shared_ptr<const env::PatientBank> bank;
    const std::vector<Job>& jobs;
    ThreadPool pool;
    const Journal* journal = nullptr;
    std::vector<char> done;  // per chunk: taken from the journal
};

} // namespace

EvalResult evaluate(const EvalConfig& config, const std::vector<NamedPolicy>& policies,
                    const std::function<void(const std::string&)>& progress, const EvalJournal* journal) {
    config.validate();
    auto cohort = anatomy::Cohort::byName(config.cohort);
    std::vector<std::string> ids = cohort->splitIds(anatomy::parseSplit(config.split), config.maxPatients);
    if (ids.empty()) throw Error("no patients in split '" + config.split + "' of cohort '" + config.cohort + "'");

    auto bank = std::make_shared<const env::PatientBank>(cohort, config.sim, 8, std::vector<std::string>{},
                                                         config.env.heartBeats() ? config.env.heartKeyframes : 0);
    const std::map<std::string, cv::Mat> templateImages = renderTemplateImages(config, *cohort, bank, ids);

    // The episode list: identical for every policy. Custom goals are on their own patients:
    // the split's patients are built only for the other goal types. The goals file is read
    // first: a bad one is refused before any patient is built.
    std::vector<Job> jobs;
    Rng rng(config.seed);
    const bool splitGoals = std::any_of(config.goalTypes.begin(), config.goalTypes.end(), [](const std::string& t) { return t != "custom"; });
    const bool customGoals = std::count(config.goalTypes.begin(), config.goalTypes.end(), "custom") > 0;
    if (customGoals && !fs::exists(config.goalFile)) throw Error(config.goalFile + ": no such goals file");
    const curriculum::CustomGoals goals = customGoals ? curriculum::loadCustomGoals(config.goalFile) : curriculum::CustomGoals{};
    if (splitGoals) addSplitJobs(config, bank, ids, templateImages, rng, jobs);
    EvalResult result;
    if (customGoals) addCustomJobs(config, bank, goals, rng, jobs, result.skippedGoals);
    drawPhases(config.env, config.seed, jobs);

    // A goal type none of the patients can pose (their views missing) is a wrong request.
    for (const auto& type : config.goalTypes)
        if (type != "custom" && std::none_of(jobs.begin(), jobs.end(), [&](const auto& j) { return j.goalType == type; }))
            throw GoalTypeError("goal type '" + type + "' has no episodes: the " + config.cohort + " cohort's " + config.split +
                                " patients do not show the views it needs" +
                                (type == "cross" ? " (two of the cross views)" : std::string()));

    EpisodeRunner runner(config, policies, bank, jobs);
    std::optional<Journal> kept;
    if (journal) {
        kept.emplace(journal->path, journalIdentity(config, policies, jobs, journal->identity));
        runner.keepJournal(*kept, journal->resume && fs::exists(journal->path), progress);
    }
    runner.run(progress);
    const size_t np = policies.size();
    for (size_t p = 0; p < np; ++p) {
        size_t count = 0;
        for (size_t j = 0; j < jobs.size(); ++j)
            if (runner.ran[j * np + p]) result.episodes.push_back(runner.records[j * np + p]), ++count;
        if (progress) progress("evaluated " + policies[p].name + ": " + std::to_string(count) + " episodes");
    }
    return result;
}

} // namespace teesim::eval
