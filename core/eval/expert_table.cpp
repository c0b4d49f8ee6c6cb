#include "eval/expert_table.h"

#include "common/digest.h"
#include "common/thread_pool.h"
#include "probe/expert.h"
#include "views/view_catalogue.h"

#include <algorithm>
#include <cstdio>
#include <map>

namespace teesim::eval {

namespace {

std::vector<ExpertEpisode> patientEpisodes(const env::PatientContext& ctx, const std::string& patient,
                                           const std::vector<const views::ViewDefinition*>& viewList, int maxMoves) {
    std::vector<ExpertEpisode> out;
    for (const auto* from : viewList) {
        const auto start = ctx.viewStates.find(from->id);
        if (start == ctx.viewStates.end()) continue;
        for (const auto* to : viewList) {
            const auto goal = ctx.viewStates.find(to->id);
            if (to == from || goal == ctx.viewStates.end()) continue;
            const probe::ExpertPath p = probe::expertPath(*ctx.kinematics, ctx.limits, start->second, goal->second, {}, maxMoves);
            ExpertEpisode e{patient, from->id, to->id, from->group, to->group, start->second.toArray(), goal->second.toArray()};
            e.reached = p.reached;
            e.moves = p.moves();
            e.pathMm = p.pathMm;
            e.straightMm = (ctx.kinematics->forward(goal->second).plane.originMm - ctx.kinematics->forward(start->second).plane.originMm).norm();
            e.finalPositionMm = p.finalError.positionMm;
            e.finalAngleDeg = p.finalError.angleDeg;
            out.push_back(e);
        }
    }
    return out;
}

struct Row {
    int episodes = 0, reached = 0, mostMoves = 0;
    double moves = 0;
    std::vector<double> ratios;
    void add(const ExpertEpisode& e) {
        ++episodes;
        reached += e.reached;
        moves += e.moves;
        mostMoves = std::max(mostMoves, e.moves);
        if (e.straightMm >= kMinStraightMm) ratios.push_back(e.pathMm / e.straightMm);
    }
    std::string line(const std::string& name) {
        std::sort(ratios.begin(), ratios.end());
        char b[256];
        const std::string ratio = ratios.empty() ? "—" : (std::snprintf(b, sizeof b, "%.2f", ratios[ratios.size() / 2]), std::string(b));
        std::snprintf(b, sizeof b, "| %s | %d | %.1f %% | %.1f | %d | %s |\n", name.c_str(), episodes, 100.0 * reached / std::max(1, episodes),
                      moves / std::max(1, episodes), mostMoves, ratio.c_str());
        return b;
    }
};

} // namespace

ExpertTable runExpertTable(const env::PatientBank& bank, const std::vector<std::string>& patients, const std::vector<std::string>& views,
                           int maxMoves, int threads) {
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    std::vector<const views::ViewDefinition*> viewList;
    for (const auto& group : catalogue.groups())
        for (const auto* v : catalogue.group(group))
            if (views.empty() || std::find(views.begin(), views.end(), v->id) != views.end()) viewList.push_back(v);
    std::vector<std::vector<ExpertEpisode>> perPatient(patients.size());
    ThreadPool pool(std::max(0, threads - 1));
    pool.parallelFor(int(patients.size()), [&](int i) {
        perPatient[size_t(i)] = patientEpisodes(*bank.get(patients[size_t(i)]), patients[size_t(i)], viewList, maxMoves);
    });
    ExpertTable t;
    Digest digest;
    for (size_t i = 0; i < patients.size(); ++i) {
        for (const auto& e : perPatient[i]) {
            for (const std::string* s : {&e.patient, &e.startView, &e.goalView}) digest.add(*s);
            for (const auto& pose : {e.start, e.goal}) digest.add(pose.data(), sizeof(double) * pose.size());
            t.episodes.push_back(e);
        }
    }
    t.digest = digest.hex();
    return t;
}

std::string ExpertTable::markdown() const {
    std::map<std::pair<std::string, std::string>, Row> groups;
    Row all;
    for (const auto& e : episodes) {
        groups[{e.startGroup, e.goalGroup}].add(e);
        all.add(e);
    }
    std::string md = "| start group → goal group | episodes | reached | moves (mean) | moves (most) | path / straight distance (median) |\n"
                     "|---|---|---|---|---|---|\n";
    for (auto& [key, row] : groups) md += row.line(key.first + " → " + key.second);
    md += all.line("all");
    return md;
}

std::string ExpertTable::csv() const {
    std::string out = "patient,start_view,goal_view,reached,moves,path_mm,straight_mm,final_position_mm,final_angle_deg\n";
    char b[320];
    for (const auto& e : episodes) {
        std::snprintf(b, sizeof b, "%s,%s,%s,%d,%d,%.3f,%.3f,%.3f,%.3f\n", e.patient.c_str(), e.startView.c_str(), e.goalView.c_str(), int(e.reached),
                      e.moves, e.pathMm, e.straightMm, e.finalPositionMm, e.finalAngleDeg);
        out += b;
    }
    return out;
}

} // namespace teesim::eval
