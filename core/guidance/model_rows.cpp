#include "guidance/model_rows.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "rl/crl_agent.h"
#include "probe/probe_state.h"

#include <algorithm>
#include <cstdio>
#include <limits>
#include <mutex>

namespace teesim::guidance {

void evaluateAsTrained(eval::EvalConfig& c, const rl::ModelInfo& model, bool crossViewsFromModel) {
    if (model.actionScale) {
        const probe::DofVector& a = *model.actionScale;
        c.env.actionScale = {a[0], a[1], a[2], a[3], a[4]};
    }
    if (crossViewsFromModel) {
        std::vector<std::string> trained;
        for (const auto& v : model.startViews)
            if (v != "me_5ch") trained.push_back(v);
        if (trained.size() >= 2) c.crossViews = trained;
    }
    c.env.observationSize = model.agent.observationSize;
    c.env.episodeLength = model.episodeLength.value_or(c.env.episodeLength);
    c.sim = model.simulator;
}


double searchFromScoreOf(eval::GuidanceMode mode, const rl::ModelInfo& model, const std::string& option) {
    if (mode != eval::GuidanceMode::Hybrid) return eval::searchFromScore(mode, nullptr);
    if (!model.calibration)
        throw UsageError(model.path + ": " + option + " needs a calibrated model (tee-cli calibrate --model " + model.path + ")");
    return eval::searchFromScore(mode, &*model.calibration);
}

double nearScoreOf(eval::GuidanceMode mode, double nearScore) {
    if (mode == eval::GuidanceMode::Search) return -std::numeric_limits<double>::infinity();
    return mode == eval::GuidanceMode::Hybrid ? nearScore : std::numeric_limits<double>::infinity();
}

eval::ReadingFn modelReading(const SharedModel& model, const std::shared_ptr<rl::CrlAgent>& crl, double near) {
    return [model, crl, near](const cv::Mat& o, const cv::Mat& g) {
        std::lock_guard lock(*model.mutex);
        return crl->guideHybrid(o.data, g.data, near);
    };
}

eval::NamedPolicy modelPolicy(const std::string& name, const std::map<std::string, SharedModel>& byView,
                              eval::GuidanceMode mode, double nearScore) {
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
    auto toDouble = [](const std::array<float, probe::kDof>& a) { return probe::DofVector{a[0], a[1], a[2], a[3], a[4]}; };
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
        std::vector<probe::DofVector> out(views.size());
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

eval::NamedPolicy trainerPolicy(const std::string& name, const SharedModel& model, eval::GuidanceMode mode, double nearScore,
                                const std::optional<eval::GoalConfidence>& calibration, const probe::ActionScale& step) {
    const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(model.agent);
    if (!crl) throw Error(name + ": --as-trainer needs a CRL model (this one is " + model.agent->config().preset + ")");
    const eval::ReadingFn read = modelReading(model, crl, nearScoreOf(mode, nearScore));
    const int side = crl->config().observationSize;
    eval::NamedPolicy p;
    p.name = name;
    p.stopAtGoal = true;
    p.make = [](uint64_t, const std::string&) { return eval::PolicyFn([](const cv::Mat&, const cv::Mat&) { return probe::DofVector{}; }); };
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

eval::MeterFn modelMeter(const SharedModel& model, const rl::ModelInfo& info) {
    const auto crl = std::dynamic_pointer_cast<rl::CrlAgent>(model.agent);
    if (!crl || !info.calibration) return {};
    const eval::GoalConfidence cal = *info.calibration;
    return [model, crl, cal](const cv::Mat& o, const cv::Mat& g) {
        std::lock_guard lock(*model.mutex);
        const rl::CrlAgent::Guidance r = crl->guide(o.data, g.data, true);
        // A rule that reads the forecast is the trainer's (the --as-trainer rows): the meter is its band.
        const bool readsForecast = cal.unsureRule && cal.unsureRule->needsForecast();
        return !readsForecast && cal.unsure(r) ? eval::MeterReading::Unsure : eval::MeterReading(int(cal.band(r.goalScore)));
    };
}

} // namespace teesim::guidance
