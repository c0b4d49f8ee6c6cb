// The evaluation's tables: Markdown per goal type (view to view split by group), per pair and
// per view, the meter's table, the episodes' CSV and the error plots.

#include "eval/evaluator.h"

#include "common/atomic_file.h"
#include "eval/goal_confidence.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>

namespace teesim::eval {

namespace {
struct Stats {
    double meanP = 0, stdP = 0, meanA = 0, stdA = 0, reached = 0, harm = 0;
    size_t n = 0, taughtKnown = 0, taught = 0;  // of the reached episodes
};
Stats statsOf(const std::vector<const EpisodeRecord*>& rs) {
    Stats s;
    s.n = rs.size();
    if (rs.empty()) return s;
    for (const auto* r : rs) {
        s.meanP += r->positionMm, s.meanA += r->angleDeg, s.reached += r->reached, s.harm += r->harmed();
        if (r->reached && r->taughtWay) ++s.taughtKnown, s.taught += *r->taughtWay;
    }
    s.meanP /= s.n, s.meanA /= s.n, s.reached /= s.n, s.harm /= s.n;
    for (const auto* r : rs) s.stdP += std::pow(r->positionMm - s.meanP, 2), s.stdA += std::pow(r->angleDeg - s.meanA, 2);
    s.stdP = std::sqrt(s.stdP / s.n), s.stdA = std::sqrt(s.stdA / s.n);
    return s;
}
// The table an episode's row is in: its goal type, view to view split by whether the two views
// are of one group.
std::string tableOf(const EpisodeRecord& e) {
    return e.goalType == "cross" && betweenGroups(e.startView, e.view) ? "cross-groups" : e.goalType;
}
const char* goalTitle(const std::string& t) {
    if (t == "patient") return "Standard views (ME AV SAX, 2CH, 4CH, LAX), Patient goals";
    if (t == "5ch") return "ME 5CH (unseen), Patient goals";
    if (t == "template") return "ME 2CH / 4CH, Template goals";
    if (t == "cross") return "View to view (start at one view, the goal another view of the same patient, of its group)";
    if (t == "cross-groups") return "View to view between groups (the steps the expert needs plus 50 %)";
    if (t == "custom") return "Custom goals (saved in the trainer, each on its patient)";
    if (t == "bookmarks") return "Bookmarks at every library view (starts around the view)";
    if (t == "random") return "Random reachable goals (the steps the expert needs plus 50 %)";
    return "ME LAA";
}
} // namespace

namespace {
// The distinct values of a field, in order of first appearance.
std::vector<std::string> distinct(const std::vector<EpisodeRecord>& episodes, std::string EpisodeRecord::*field) {
    std::vector<std::string> out;
    for (const auto& e : episodes)
        if (std::find(out.begin(), out.end(), e.*field) == out.end()) out.push_back(e.*field);
    return out;
}

std::vector<std::string> distinctTables(const std::vector<EpisodeRecord>& episodes) {
    std::vector<std::string> out;
    for (const auto& e : episodes)
        if (std::find(out.begin(), out.end(), tableOf(e)) == out.end()) out.push_back(tableOf(e));
    return out;
}

std::vector<const EpisodeRecord*> select(const std::vector<EpisodeRecord>& episodes, const std::function<bool(const EpisodeRecord&)>& keep) {
    std::vector<const EpisodeRecord*> out;
    for (const auto& e : episodes)
        if (keep(e)) out.push_back(&e);
    return out;
}

// One table per goal type, a row per policy.
std::string goalTypeTables(const std::vector<EpisodeRecord>& episodes) {
    std::string md;
    char buf[512];
    const auto policies = distinct(episodes, &EpisodeRecord::policy);
    for (const auto& t : distinctTables(episodes)) {
        md += std::string("### ") + goalTitle(t) +
              "\n\n| policy | angle error (deg) | position error (mm) | reached | harm | reached the taught way | episodes |\n"
              "|---|---|---|---|---|---|---|\n";
        for (const auto& p : policies) {
            const auto rs = select(episodes, [&](const EpisodeRecord& e) { return tableOf(e) == t && e.policy == p; });
            if (rs.empty()) continue;  // a per-view policy without a model for these goals
            const Stats s = statsOf(rs);
            const std::string taught = s.taughtKnown ? std::to_string(int(std::lround(100.0 * double(s.taught) / double(s.taughtKnown)))) + " %" : "–";
            std::snprintf(buf, sizeof buf, "| %s | %.2f ± %.2f | %.2f ± %.2f | %.0f %% | %.1f %% | %s | %zu |\n", p.c_str(), s.meanA, s.stdA,
                          s.meanP, s.stdP, 100 * s.reached, 100 * s.harm, taught.c_str(), s.n);
            md += buf;
        }
        md += "\n";
    }
    return md;
}

// View to view per ordered pair: how often each policy gets from one view to the other.
std::string crossPairTable(const std::vector<EpisodeRecord>& episodes) {
    std::string md = "### View to view, per pair\n\n| start view | goal view | policy | reached | angle error (deg) | position error (mm) |\n|---|---|---|---|---|---|\n";
    char buf[512];
    std::vector<std::pair<std::string, std::string>> pairs;
    for (const auto& e : episodes)
        if (e.goalType == "cross" && std::find(pairs.begin(), pairs.end(), std::make_pair(e.startView, e.view)) == pairs.end())
            pairs.emplace_back(e.startView, e.view);
    const auto policies = distinct(episodes, &EpisodeRecord::policy);
    for (const auto& [from, to] : pairs)
        for (const auto& p : policies) {
            const auto rs = select(episodes, [&](const EpisodeRecord& e) {
                return e.goalType == "cross" && e.startView == from && e.view == to && e.policy == p;
            });
            if (rs.empty()) continue;
            const Stats s = statsOf(rs);
            std::snprintf(buf, sizeof buf, "| %s | %s | %s | %.0f %% | %.2f ± %.2f | %.2f ± %.2f |\n", from.c_str(), to.c_str(), p.c_str(),
                          100 * s.reached, s.meanA, s.stdA, s.meanP, s.stdP);
            md += buf;
        }
    return md + "\n";
}

std::string perViewTable(const std::vector<EpisodeRecord>& episodes) {
    std::string md = "### Per view\n\n| goal type | view | policy | reached | angle error (deg) | position error (mm) |\n|---|---|---|---|---|---|\n";
    char buf[512];
    const auto policies = distinct(episodes, &EpisodeRecord::policy);
    const auto views = distinct(episodes, &EpisodeRecord::view);
    for (const auto& t : distinct(episodes, &EpisodeRecord::goalType))
        for (const auto& v : views)
            for (const auto& p : policies) {
                const auto rs = select(episodes, [&](const EpisodeRecord& e) { return e.goalType == t && e.view == v && e.policy == p; });
                if (rs.empty()) continue;
                const Stats s = statsOf(rs);
                std::snprintf(buf, sizeof buf, "| %s | %s | %s | %.0f %% | %.2f ± %.2f | %.2f ± %.2f |\n", t.c_str(), v.c_str(), p.c_str(),
                              100 * s.reached, s.meanA, s.stdA, s.meanP, s.stdP);
                md += buf;
            }
    return md;
}

// One row of the meter table: what the meter showed at the start and at the end of the
// episodes, and how often it said "at the goal" at the end of an episode that missed.
std::string meterRow(const std::string& label, const std::string& policy, const std::vector<const EpisodeRecord*>& rs) {
    auto share = [&](auto pred) {
        return 100.0 * double(std::count_if(rs.begin(), rs.end(), pred)) / double(rs.size());
    };
    auto shares = [&](MeterReading EpisodeRecord::*when) {
        char b[128];
        std::snprintf(b, sizeof b, "%.0f / %.0f / %.0f / %.0f %%", share([&](const auto* r) { return r->*when == MeterReading::Far; }),
                      share([&](const auto* r) { return r->*when == MeterReading::Closer; }),
                      share([&](const auto* r) { return r->*when == MeterReading::AtGoal; }),
                      share([&](const auto* r) { return r->*when == MeterReading::Unsure; }));
        return std::string(b);
    };
    // The share of the episodes `ended` picks that ended with the meter at "at the goal".
    auto falseAtGoal = [&](auto ended) {
        const auto n = std::count_if(rs.begin(), rs.end(), ended);
        const auto at = std::count_if(rs.begin(), rs.end(), [&](const auto* r) { return ended(r) && r->endMeter == MeterReading::AtGoal; });
        return n ? std::to_string(int(std::lround(100.0 * double(at) / double(n)))) + " % of " + std::to_string(n) : std::string("–");
    };
    const std::string missed = falseAtGoal([](const auto* r) { return !r->reached; });
    const std::string far = falseAtGoal([](const auto* r) { return bandOfError({r->positionMm, r->angleDeg}) == GoalBand::Far; });
    char buf[512];
    std::snprintf(buf, sizeof buf, "| %s | %s | %s | %s | %s | %s | %zu |\n", label.c_str(), policy.c_str(),
                  shares(&EpisodeRecord::startMeter).c_str(), shares(&EpisodeRecord::endMeter).c_str(), missed.c_str(), far.c_str(), rs.size());
    return buf;
}

// For the policies with a meter: per goal type, and per view for custom goals.
std::string meterTable(const std::vector<EpisodeRecord>& episodes) {
    if (std::none_of(episodes.begin(), episodes.end(), [](const auto& e) { return e.startMeter != MeterReading::None; })) return "";
    std::string md =
        "### Goal-confidence meter (far / closer / at the goal / unsure)\n\n"
        "| goals | policy | at the start | at the end | \"at the goal\" at the end of a miss | \"at the goal\" at the end of one ending far | "
        "episodes |\n|---|---|---|---|---|---|---|\n";
    const auto policies = distinct(episodes, &EpisodeRecord::policy);
    for (const auto& t : distinctTables(episodes)) {
        std::vector<std::string> labels = {""};
        if (t == "custom") {
            const auto views = distinct(episodes, &EpisodeRecord::view);
            labels.insert(labels.end(), views.begin(), views.end());
        }
        for (const auto& v : labels)
            for (const auto& p : policies) {
                const auto rs = select(episodes, [&](const EpisodeRecord& e) {
                    return tableOf(e) == t && (v.empty() || e.view == v) && e.policy == p && e.startMeter != MeterReading::None;
                });
                if (!rs.empty()) md += meterRow(v.empty() ? t : t + ": " + v, p, rs);
            }
    }
    return md + "\n";
}
} // namespace

std::string EvalResult::markdown() const {
    const auto types = distinct(episodes, &EpisodeRecord::goalType);
    std::string md = goalTypeTables(episodes);
    if (std::count(types.begin(), types.end(), "cross")) md += crossPairTable(episodes);
    md += meterTable(episodes);
    return md + perViewTable(episodes);
}

namespace {
// A CSV field: quoted (quotes doubled) when it holds a comma, a quote or a line break.
std::string csvField(const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
}
} // namespace

std::string EvalResult::csv() const {
    std::string out =
        "policy,goal_type,view,patient,start_view,run,start_position_mm,start_angle_deg,final_position_mm,final_angle_deg,reached,"
        "start_meter,end_meter,start_goal_score,start_hold_score,start_actor_score,start_mean_score,taught_way\n";
    char buf[640];
    for (const auto& e : episodes) {
        std::snprintf(buf, sizeof buf, "%s,%s,%s,%s,%s,%d,%.4f,%.4f,%.4f,%.4f,%d,%s,%s", csvField(e.policy).c_str(), e.goalType.c_str(),
                      csvField(e.view).c_str(), csvField(e.patient).c_str(), csvField(e.startView).c_str(), e.run, e.startPositionMm,
                      e.startAngleDeg, e.positionMm, e.angleDeg,
                      int(e.reached), meterName(e.startMeter), meterName(e.endMeter));
        out += buf;
        if (const auto& r = e.startReading) {
            std::snprintf(buf, sizeof buf, ",%.4f,%.4f,%.4f,%.4f", r->goalScore, r->holdScore, r->actorScore, r->meanScore);
            out += buf;
        } else {
            out += ",,,,";
        }
        out += e.taughtWay ? (*e.taughtWay ? ",1\n" : ",0\n") : ",\n";
    }
    return out;
}

void EvalResult::writePlots(const std::string& pathPrefix) const {
    std::vector<std::string> policies, types;
    for (const auto& e : episodes) {
        if (std::find(policies.begin(), policies.end(), e.policy) == policies.end()) policies.push_back(e.policy);
        if (std::find(types.begin(), types.end(), e.goalType) == types.end()) types.push_back(e.goalType);
    }
    const cv::Scalar colours[] = {{180, 90, 20}, {40, 40, 200}, {40, 160, 40}, {160, 40, 160}, {0, 140, 200}};
    for (const auto& t : types)
        for (int metric = 0; metric < 2; ++metric) {
            const int w = 560, h = 300, bins = 20;
            const double maxV = metric == 0 ? 40.0 : 60.0;  // mm / deg shown; larger values fall in the last bin
            cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
            cv::rectangle(img, {50, 30}, {w - 10, h - 40}, cv::Scalar(200, 200, 200));
            for (size_t p = 0; p < policies.size(); ++p) {
                std::vector<double> hist(bins, 0);
                double n = 0;
                for (const auto& e : episodes)
                    if (e.goalType == t && e.policy == policies[p]) {
                        const double v = metric == 0 ? e.positionMm : e.angleDeg;
                        hist[size_t(std::min(bins - 1, int(v / maxV * bins)))] += 1;
                        n += 1;
                    }
                std::vector<cv::Point> poly;
                for (int b = 0; b < bins; ++b)
                    poly.emplace_back(50 + (w - 60) * (2 * b + 1) / (2 * bins), h - 40 - int((h - 75) * (n > 0 ? hist[size_t(b)] / n : 0)));
                cv::polylines(img, poly, false, colours[p % 5], 2, cv::LINE_AA);
                cv::putText(img, policies[p], {w - 150, 50 + 18 * int(p)}, cv::FONT_HERSHEY_SIMPLEX, 0.45, colours[p % 5], 1, cv::LINE_AA);
            }
            const std::string title = std::string(goalTitle(t)).substr(0, 40) + (metric == 0 ? ": final position error, mm (0-40)" : ": final angle error, deg (0-60)");
            cv::putText(img, title, {52, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
            std::vector<unsigned char> bytes;
            cv::imencode(".png", img, bytes);
            writeFileAtomic(pathPrefix + t + (metric == 0 ? "_position.png" : "_angle.png"), bytes);
        }
}

} // namespace teesim::eval
