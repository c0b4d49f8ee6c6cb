// Curricula (the shipped ones load and their views plan on their patients; bad files are
// refused naming the file, task and field) and the attempt scores (kinematic metrics against
// hand-computed values for scripted input sequences).

#include "common/error.h"
#include "common/resources.h"
#include "env/patient_bank.h"
#include "curriculum/attempt_metrics.h"
#include "curriculum/curriculum.h"
#include "curriculum/custom_goals.h"
#include "curriculum/guidance_stability.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "test_util.h"

#include <limits>
#include "views/view_catalogue.h"

#include <QtTest/QtTest>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>

using namespace teesim;
using namespace teesim::curriculum;
namespace fs = std::filesystem;

namespace {

TrajectorySample sample(double t, int dof, Vec3 tip) {
    TrajectorySample s;
    s.tS = t;
    s.inputDof = dof;
    s.tipMm = tip;
    return s;
}

Json minimalCurriculum() {
    return Json::parse(R"({"format": "tee-curriculum", "version": 1, "id": "c", "title": "C",
        "defaults": {"patient": "P006"},
        "tasks": [{"id": "a", "goal_view": "me_4ch"}, {"id": "b", "goal_view": "me_2ch", "start": "me_4ch"}]})");
}

// The error message of parsing `j`, "" when it parses.
std::string refusal(const Json& j) {
    try {
        parseCurriculum(j, "test.json");
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

std::string readText(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
}

} // namespace

class TestTraining : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void metricsMatchHandComputedValues() {
        // Three separate presses of advance (one movement, three speed peaks), rotation twice in
        // quick succession, a 1.7 s pause, rotation again (a new movement), a guidance change
        // (no input) and the omniplane; the attempt ends at 6 s.
        const std::vector<TrajectorySample> s = {
            sample(0.0, -1, {0, 0, 0}),   sample(1.5, 0, {2, 0, 0}),   sample(1.7, 0, {4, 0, 0}),
            sample(1.9, 0, {6, 0, 0}),    sample(2.0, 1, {6, 0.3, 0}), sample(2.3, 1, {6, 0.6, 0}),
            sample(4.0, 1, {6, 0.9, 0}),  sample(4.2, -1, {6, 0.9, 0}), sample(4.3, 2, {6, 0.9, 0}),
        };
        const KinematicMetrics m = kinematicMetrics(s, 6.0);
        QCOMPARE(m.seconds, 6.0);
        QVERIFY(std::abs(m.pathMm - 6.9) < 1e-9);         // 3 x 2 mm + 3 x 0.3 mm
        QCOMPARE(m.movements, 4);                          // advance, rotation, rotation after the pause, omniplane
        QCOMPARE(m.peakMovements, 3);                      // the three 2 mm steps (20 mm/s); 0.3 mm steps are 3 mm/s
        QVERIFY(std::abs(m.idleS - (1.5 + 1.7 + 1.7)) < 1e-9);  // start->1.5, 2.3->4.0, 4.3->end
    }

    void aHeldKeyIsOneMovementAndOnePeak() {
        std::vector<TrajectorySample> s = {sample(0, -1, {0, 0, 0})};
        for (int i = 1; i <= 20; ++i) s.push_back(sample(0.05 * i, 0, {double(i), 0, 0}));
        const KinematicMetrics m = kinematicMetrics(s, 1.0);
        QCOMPARE(m.movements, 1);
        QCOMPARE(m.peakMovements, 1);
        QVERIFY(std::abs(m.pathMm - 20.0) < 1e-9);
        QCOMPARE(m.idleS, 0.0);
    }

    void noInputIsAllIdle() {
        const KinematicMetrics m = kinematicMetrics({sample(0, -1, {1, 2, 3})}, 30.0);
        QCOMPARE(m.movements, 0);
        QCOMPARE(m.peakMovements, 0);
        QCOMPARE(m.pathMm, 0.0);
        QCOMPARE(m.idleS, 30.0);
    }

    void scoresAgainstTheTasksThresholds() {
        CurriculumTask t;
        t.timeLimitS = 60;
        t.pass = {4.0, 8.0};
        KinematicMetrics m;
        m.seconds = 30;
        QVERIFY(scoreAttempt(t, m, {3.9, 7.9}, AttemptEnd::Submitted).passed);
        const AttemptScore far = scoreAttempt(t, m, {4.6, 7.0}, AttemptEnd::Submitted);
        QVERIFY(!far.passed);
        QCOMPARE(far.verdict, std::string("position 4.6 mm > 4 mm"));
        const AttemptScore both = scoreAttempt(t, m, {5.0, 12.25}, AttemptEnd::Submitted);
        QCOMPARE(both.verdict, std::string("position 5.0 mm > 4 mm; angle 12.2° > 8°"));
        m.seconds = 60;
        const AttemptScore late = scoreAttempt(t, m, {1, 1}, AttemptEnd::TimedOut);
        QVERIFY(!late.passed);
        QCOMPARE(late.verdict, std::string("time limit of 60 s reached"));
        QVERIFY(!scoreAttempt(t, m, {1, 1}, AttemptEnd::Abandoned).passed);
        QCOMPARE(parseAttemptEnd(toString(AttemptEnd::TimedOut)), AttemptEnd::TimedOut);
        QVERIFY_THROWS_EXCEPTION(Error, parseAttemptEnd("won"));
    }

    void theShippedCurriculaLoad() {
        std::vector<std::string> errors;
        const auto all = loadCurricula({shippedCurriculaDir()}, errors);
        QVERIFY2(errors.empty(), errors.empty() ? "" : errors.front().c_str());
        QCOMPARE(int(all.size()), 3);
        std::map<std::string, const Curriculum*> byId;
        for (const auto& c : all) byId[c.id] = &c;
        // The ASE/SCA basic perioperative exam's eleven views (Reeves et al. 2013).
        const Curriculum& basic = *byId.at("basic-perioperative");
        std::set<std::string> views;
        for (const auto& t : basic.tasks) views.insert(t.goalView);
        QCOMPARE(views, (std::set<std::string>{"me_4ch", "me_2ch", "me_lax", "me_av_lax", "me_asc_aortic_sax", "me_av_sax",
                                                "me_rv_inflow_outflow", "me_bicaval", "tg_mid_sax", "desc_aortic_sax",
                                                "desc_aortic_lax"}));
        for (const auto& t : basic.tasks) QVERIFY(t.guidance);
        for (const auto& t : byId.at("mid-oesophageal-unguided")->tasks) {
            QVERIFY(!t.guidance);
            QCOMPARE(views::ViewCatalogue::defaultCatalogue().find(t.goalView).group, std::string("mid-oesophageal"));
        }
        const Curriculum& laa = *byId.at("laa-structural");
        QCOMPARE(laa.cohort, std::string("laa"));
        for (const auto& t : laa.tasks) QCOMPARE(t.goalView, std::string("me_laa"));
        QVERIFY(std::any_of(laa.tasks.begin(), laa.tasks.end(), [](const CurriculumTask& t) { return !t.templatePatient.empty(); }));
        QCOMPARE(taskTitle(basic.tasks.front()), std::string("ME 4CH — Mid-oesophageal four-chamber"));
    }

    void everyTasksViewsPlanOnItsPatients() {
        // What a trainee is asked for exists: the goal and start views plan on the named patients.
        std::vector<std::string> errors;
        for (const auto& c : loadCurricula({shippedCurriculaDir()}, errors)) {
            env::PatientBank bank(anatomy::Cohort::byName(c.cohort));
            for (const auto& t : c.tasks) {
                for (const auto& [patient, view] : {std::pair{t.patient, t.goalView}, std::pair{t.templatePatient, t.goalView},
                                                    std::pair{t.patient, t.start}}) {
                    if (patient.empty() || view == kNeutralStart) continue;
                    const auto ctx = bank.get(patient);
                    QVERIFY2(ctx->viewStates.count(view),
                             qPrintable(QString::fromStdString(c.id + " " + t.id + ": " + view + " does not plan on " + patient)));
                }
            }
        }
    }

    void badCurriculaAreRefusedNamingFileTaskAndField() {
        QVERIFY(refusal(minimalCurriculum()).empty());
        struct Case {
            std::function<void(Json&)> edit;
            std::string expected;
        };
        const std::vector<Case> cases = {
            {[](Json& j) { j["tasks"][1]["goal_view"] = "me_6ch"; }, "test.json: task 2 'b': field 'goal_view' names an unknown view 'me_6ch'"},
            {[](Json& j) { j["tasks"][0]["patient"] = "P9999"; }, "test.json: task 1 'a': field 'patient' names no patient of the default cohort"},
            {[](Json& j) { j["tasks"][0]["colour"] = "red"; }, "test.json: task 1 'a': field 'colour' is not a curriculum field"},
            {[](Json& j) { j["tasks"][1]["start"] = "somewhere"; }, "task 2 'b': field 'start' names an unknown view 'somewhere'"},
            {[](Json& j) { j["version"] = 2; }, "test.json: field 'version' is 2; this trainer reads version 1"},
            {[](Json& j) { j["format"] = "tee-session"; }, "field 'format' is 'tee-session'"},
            {[](Json& j) { j["tasks"] = Json::array(); }, "field 'tasks' must be a non-empty array"},
            {[](Json& j) { j["tasks"][1]["id"] = "a"; }, "task 2 'a': field 'id' repeats"},
            {[](Json& j) { j["tasks"][0]["time_limit_s"] = 0; }, "task 1 'a': field 'time_limit_s' must be a number above 0"},
            {[](Json& j) { j["tasks"][0]["time_limit_s"] = "long"; }, "task 1 'a': field 'time_limit_s' has the wrong type"},
            {[](Json& j) { j["tasks"][0]["pass"] = Json{{"position_mm", -1}}; }, "task 1 'a': pass: field 'position_mm' must be a number above 0"},
            {[](Json& j) { j["tasks"][0]["pass"] = Json{{"distance", 3}}; }, "task 1 'a': pass: field 'distance' is not a curriculum field"},
            {[](Json& j) { j["tasks"][0]["goal_source"] = "template"; }, "task 1 'a': field 'template_patient' is missing"},
            {[](Json& j) { j["tasks"][0]["goal_source"] = "template"; j["tasks"][0]["template_patient"] = "P006"; },
             "field 'template_patient' is the task's own patient"},
            {[](Json& j) { j["tasks"][0]["goal_source"] = "atlas"; }, "field 'goal_source' must be \"patient\" or \"template\""},
            {[](Json& j) { j["cohort"] = "paediatric"; }, "test.json: field 'cohort' unknown cohort 'paediatric'"},
            {[](Json& j) { j["defaults"]["id"] = "x"; }, "test.json: defaults: field 'id' belongs to each task"},
            {[](Json& j) { j["tasks"][0]["guidance"] = "yes"; }, "task 1 'a': field 'guidance' has the wrong type"},
            {[](Json& j) { j.erase("title"); }, "test.json: field 'title' is missing"},
        };
        for (const auto& c : cases) {
            Json j = minimalCurriculum();
            c.edit(j);
            const std::string message = refusal(j);
            QVERIFY2(contains(message, c.expected), qPrintable(QString::fromStdString("got '" + message + "', expected '" + c.expected + "'")));
        }
    }

    void aBadFileInTheFolderIsReportedAndTheOthersLoad() {
        const fs::path dir = fs::temp_directory_path() / "tee_test_curricula";
        fs::remove_all(dir);
        fs::create_directories(dir);
        std::ofstream(dir / "a.json") << minimalCurriculum().dump();
        std::ofstream(dir / "b.json") << "{\"format\": \"tee-curriculum\", \"version\": 1, ";  // truncated
        Json other = minimalCurriculum();
        std::ofstream(dir / "c.json") << other.dump();  // the same id as a.json
        other["id"] = "d";
        std::ofstream(dir / "d.json") << other.dump();
        std::ofstream(dir / "notes.txt") << "not a curriculum";
        std::vector<std::string> errors;
        const auto all = loadCurricula({dir.string()}, errors);
        QCOMPARE(int(all.size()), 2);
        QCOMPARE(all[0].id, std::string("c"));
        QCOMPARE(all[1].id, std::string("d"));
        QCOMPARE(int(errors.size()), 2);
        QVERIFY(contains(errors[0], "b.json"));
        QVERIFY(contains(errors[1], "c.json: field 'id': 'c' is another curriculum's id"));
        fs::remove_all(dir);
    }

    void savedGoalsRoundTripAndBadFilesAreRefused() {
        const fs::path dir = fs::temp_directory_path() / "tee_test_goals";
        fs::remove_all(dir);
        CustomGoals goals = loadCustomGoals((dir / "goals.json").string());  // no file yet: no goals
        QVERIFY(goals.goals.empty());
        cv::Mat img(80, 120, CV_8UC1);
        cv::randu(img, 0, 255);
        CustomGoal pose;
        pose.name = "bookmark";
        pose.patient = "P006";
        pose.pose = probe::ProbeState{30, 5, 60, 4, -2};
        pose.view = "me_laa";
        const CustomGoal stored = addCustomGoal(goals, pose, img);
        QVERIFY(fs::exists(goals.imagePath(stored)));
        QVERIFY(!stored.created.empty());
        CustomGoal imageOnly;
        imageOnly.name = "screenshot";
        imageOnly.source = "/somewhere/shot.png";
        addCustomGoal(goals, imageOnly, img);
        // A taken name is refused and nothing changes on disk.
        const std::string before = loadJsonFile(goals.path).dump();
        QVERIFY_THROWS_EXCEPTION(Error, addCustomGoal(goals, pose, img));
        QCOMPARE(loadJsonFile(goals.path).dump(), before);
        // A batch with a name repeated inside it, or a bad image, adds nothing: the file is as
        // it was and no image of the batch is left behind.
        auto imagesOnDisk = [&] {
            int n = 0;
            for (const auto& e : fs::directory_iterator(dir)) n += e.path().extension() == ".png";
            return n;
        };
        CustomGoal first = pose, second = pose;
        first.name = "batch 1";
        second.name = "batch 2";
        try {
            addCustomGoals(goals, {first, second, first}, {img, img, img});
            QFAIL("a name given twice in one batch was accepted");
        } catch (const Error& e) {
            QVERIFY2(std::string(e.what()).find("twice") != std::string::npos, e.what());
        }
        QVERIFY_THROWS_EXCEPTION(Error, addCustomGoals(goals, {first, second}, {img, cv::Mat()}));
        QVERIFY_THROWS_EXCEPTION(Error, addCustomGoals(goals, {first, second}, {img}));
        QCOMPARE(loadJsonFile(goals.path).dump(), before);
        QCOMPARE(int(goals.goals.size()), 2);
        QCOMPARE(imagesOnDisk(), 2);
        {
            // A good batch lands in one write, each goal with its own image.
            CustomGoals other = loadCustomGoals((dir / "batch" / "goals.json").string());
            const auto added = addCustomGoals(other, {first, second}, {img, img});
            QCOMPARE(int(added.size()), 2);
            QVERIFY(added[0].image != added[1].image && fs::exists(other.imagePath(added[1])));
            QCOMPARE(int(loadCustomGoals(other.path).goals.size()), 2);
            // A file that cannot be written (a folder in its place) leaves none of the images.
            const fs::path blocked = dir / "blocked";
            fs::create_directories(blocked / "goals.json");
            CustomGoals none;
            none.path = (blocked / "goals.json").string();
            QVERIFY_THROWS_EXCEPTION(Error, addCustomGoals(none, {first, second}, {img, img}));
            QVERIFY(none.goals.empty());
            QCOMPARE(int(std::distance(fs::directory_iterator(blocked), fs::directory_iterator())), 1);
        }
        const CustomGoals back = loadCustomGoals(goals.path);
        QCOMPARE(int(back.goals.size()), 2);
        QVERIFY(back.find("bookmark")->hasPose() && *back.find("bookmark")->pose == *pose.pose);
        QVERIFY(!back.find("screenshot")->hasPose());
        QCOMPARE(back.find("bookmark")->view, std::string("me_laa"));
        QVERIFY(back.find("screenshot")->view.empty());
        QCOMPARE(int(back.forPatient("default", "P006").size()), 2);  // its own pose goal and every image goal
        QCOMPARE(int(back.forPatient("default", "P007").size()), 1);
        const cv::Mat read = readGoalImage(back.imagePath(*back.find("bookmark")));
        QCOMPARE(cv::norm(read, img, cv::NORM_INF), 0.0);
        QCOMPARE(goalObservation(read, 64).size(), cv::Size(64, 64));

        // Bad files: each refused naming the goal and the field.
        auto refusal = [](const std::string& text) {
            try {
                parseCustomGoals(Json::parse(text), "g.json");
            } catch (const Error& e) {
                return std::string(e.what());
            }
            return std::string();
        };
        const std::string head = R"({"format": "tee-goals", "version": 1, "goals": [)";
        QVERIFY(contains(refusal(R"({"format": "tee-goals", "version": 2, "goals": []})"), "field 'version'"));
        QVERIFY(contains(refusal(R"({"format": "tee-curriculum", "version": 1, "goals": []})"), "field 'format'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png", "colour": 1}]})"), "goal 1 'a': field 'colour'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "../a.png"}]})"), "field 'image'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png", "patient": "P006", "pose": [1, 2]}]})"), "field 'pose'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png", "patient": "P99999", "pose": [1, 2, 3, 4, 5]}]})"),
                         "field 'patient'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png", "patient": "P006"}]})"), "field 'pose'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png", "view": "me_laa"}]})"), "field 'view'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png", "patient": "P006", "pose": [1, 2, 3, 4, 5], "view": ""}]})"),
                         "field 'view'"));
        QVERIFY(contains(refusal(head + R"({"name": "a", "image": "a.png"}, {"name": "a", "image": "b.png"}]})"),
                         "goal 2 'a': field 'name'"));
        // A file whose image went missing is refused naming the image.
        fs::remove(back.imagePath(*back.find("screenshot")));
        try {
            loadCustomGoals(back.path);
            QFAIL("loaded a goals file with a missing image");
        } catch (const Error& e) {
            QVERIFY2(contains(e.what(), "screenshot") && contains(e.what(), "missing"), e.what());
        }
        // Goal images: unreadable, too small and blank files are refused naming the file.
        const std::string junk = (dir / "junk.png").string(), small = (dir / "small.png").string(), blank = (dir / "blank.png").string();
        std::ofstream(junk) << "not an image";
        cv::imwrite(small, cv::Mat(20, 200, CV_8UC1, cv::Scalar(9)));
        cv::imwrite(blank, cv::Mat(100, 100, CV_8UC1, cv::Scalar(40)));
        for (const auto& [file, word] : std::vector<std::pair<std::string, std::string>>{
                 {junk, "cannot be read"}, {small, "too small"}, {blank, "blank"}, {(dir / "none.png").string(), "no such file"}}) {
            try {
                readGoalImage(file);
                QFAIL(file.c_str());
            } catch (const Error& e) {
                QVERIFY2(contains(e.what(), file) && contains(e.what(), word), e.what());
            }
        }
        fs::remove_all(dir);
    }

    void reversingSuggestionsAreDetected() {
        GuidanceStability s;
        // Steady suggestions (the same way on the strongest DOF) never reverse.
        for (int i = 0; i < 10; ++i) s.add({0, 0.8, 0.1 * (i % 2 ? 1 : -1), 0, 0});
        QCOMPARE(s.reversals(), 0);
        QVERIFY(!s.reversing());
        // Back and forth on rotation: a reversal per change of sign.
        s.reset();
        s.add({0, 0.8, 0, 0, 0});
        s.add({0, -0.6, 0, 0, 0});
        QCOMPARE(s.reversals(), 1);
        s.add({0, 0.7, 0, 0, 0});
        QVERIFY(!s.reversing());
        s.add({0, -0.9, 0, 0, 0});
        QCOMPARE(s.reversals(), 3);
        QVERIFY(s.reversing());
        // Moves too small to count, or on another DOF, are not reversals.
        s.reset();
        for (int i = 0; i < 8; ++i) s.add({0, (i % 2 ? 1 : -1) * (kReversalMinAction / 2), 0, 0, 0});
        QCOMPARE(s.reversals(), 0);
        s.reset();
        for (int i = 0; i < 8; ++i) s.add(i % 2 ? std::array<double, 5>{0.8, 0, 0, 0, 0} : std::array<double, 5>{0, -0.8, 0, 0, 0});
        QCOMPARE(s.reversals(), 0);
        // Only the window counts: steady moves after the oscillation clear it.
        s.reset();
        for (int i = 0; i < 6; ++i) s.add({0, i % 2 ? 0.8 : -0.8, 0, 0, 0});
        QVERIFY(s.reversing());
        for (int i = 0; i < kReversalWindow; ++i) s.add({0, 0.8, 0, 0, 0});
        QVERIFY(!s.reversing());
    }

    void goalConfidenceCalibratesSeparatingBands() {
        // A score that knows the distance (a similarity of the images): the calibration must
        // order the thresholds, put most samples in their band and round-trip through JSON.
        eval::CalibrationConfig c;
        c.maxPatients = 1;
        c.samplesPerGoal = 12;
        c.goalViews = {"me_4ch", "me_2ch", "me_lax", "me_av_sax"};
        auto similarity = [](const cv::Mat& o, const cv::Mat& g) {
            cv::Mat a, b;
            cv::GaussianBlur(o, a, {0, 0}, 2.0);
            cv::GaussianBlur(g, b, {0, 0}, 2.0);
            return -cv::norm(a, b, cv::NORM_L1) / double(o.total());
        };
        const eval::GoalConfidence g = eval::calibrateGoalConfidence(c, similarity);
        QCOMPARE(g.samples, 4 * (12 + c.crossSamplesPerGoal));  // near each goal, and at the other views
        QVERIFY(g.closerScore <= g.atGoalScore);
        QVERIFY(g.unsureScore <= g.closerScore);
        int total = 0;
        for (const auto& row : g.confusion)
            for (int n : row) total += n;
        QCOMPARE(total, g.samples);
        for (int b = 0; b < 3; ++b) QVERIFY2(g.confusion[size_t(b)][0] + g.confusion[size_t(b)][1] + g.confusion[size_t(b)][2] > 0, eval::bandName(eval::GoalBand(b)));
        QVERIFY2(g.accuracy() > 0.5, g.markdown().c_str());
        QCOMPARE(g.band(g.atGoalScore), eval::GoalBand::AtGoal);
        QCOMPARE(g.band(g.closerScore - 1e-9), eval::GoalBand::Far);
        const eval::GoalConfidence back = eval::GoalConfidence::fromJson(g.toJson(), "t");
        QCOMPARE(back.atGoalScore, g.atGoalScore);
        QCOMPARE(back.confusion, g.confusion);
        QCOMPARE(eval::bandOfError({4, 9}), eval::GoalBand::AtGoal);
        QCOMPARE(eval::bandOfError({12, 9}), eval::GoalBand::Closer);
        QCOMPARE(eval::bandOfError({4, 40}), eval::GoalBand::Far);
        Json bad = g.toJson();
        bad["closer_score"] = g.atGoalScore + 1;
        QVERIFY_THROWS_EXCEPTION(Error, eval::GoalConfidence::fromJson(bad, "t"));
        bad = g.toJson();
        bad.erase("unsure_score");
        QVERIFY_THROWS_EXCEPTION(Error, eval::GoalConfidence::fromJson(bad, "t"));
    }

    void blindPoliciesEndWhereTheyWouldWithImages() {
        // Stay still and random are stepped without rendering; the same policies told to
        // look end every episode at the same errors.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 2;
        c.goalTypes = {"patient", "5ch"};
        c.env.episodeLength = 12;
        auto looking = [](eval::NamedPolicy p) {
            p.name += " (looking)";
            p.blind = false;
            return p;
        };
        QVERIFY(eval::stayStillPolicy().blind && eval::randomPolicy().blind);
        const eval::EvalResult r = eval::evaluate(c, {eval::stayStillPolicy(), eval::randomPolicy(), looking(eval::stayStillPolicy()),
                                                      looking(eval::randomPolicy())});
        std::map<std::string, std::vector<const eval::EpisodeRecord*>> byPolicy;
        for (const auto& e : r.episodes) byPolicy[e.policy].push_back(&e);
        QCOMPARE(byPolicy.size(), size_t(4));
        for (const std::string name : {"stay still", "random"}) {
            const auto& blind = byPolicy.at(name);
            const auto& seeing = byPolicy.at(name + " (looking)");
            QCOMPARE(blind.size(), size_t(10));
            QCOMPARE(blind.size(), seeing.size());
            for (size_t i = 0; i < blind.size(); ++i) {
                QCOMPARE(blind[i]->view, seeing[i]->view);
                QCOMPARE(blind[i]->positionMm, seeing[i]->positionMm);
                QCOMPARE(blind[i]->angleDeg, seeing[i]->angleDeg);
                QCOMPARE(blind[i]->reached, seeing[i]->reached);
            }
        }
        // Random moves: its episodes end elsewhere than they start.
        QVERIFY(byPolicy.at("random")[0]->positionMm != byPolicy.at("random")[0]->startPositionMm);
        // Without rendering an environment still steps the poses and measures the errors.
        auto bank = std::make_shared<const env::PatientBank>(anatomy::Cohort::byName("default"), usim::SimulatorConfig{}, 2,
                                                             std::vector<std::string>{"me_4ch"});
        env::EnvConfig ec;
        ec.startViews = {"me_4ch"};
        env::NavigationEnv blindEnv(bank, {"P006"}, ec, 3), seeingEnv(bank, {"P006"}, ec, 3);
        blindEnv.setRendering(false);
        env::StepResult a = blindEnv.reset(), b = seeingEnv.reset();
        QVERIFY(a.observation.image.empty() && blindEnv.goalImage().empty() && !b.observation.image.empty());
        a = blindEnv.step({1, 0, 0, 0, 0});
        b = seeingEnv.step({1, 0, 0, 0, 0});
        QCOMPARE(a.error.positionMm, b.error.positionMm);
    }

    void batchedPoliciesEndWhereTheyWouldOneEpisodeAtATime() {
        // A policy given as a batch (the models: one call for the lockstep episodes) ends
        // every episode where the same policy acting for one episode at a time does, with
        // episodes of two lengths side by side and a view it has no model for left out.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 3;
        c.goalTypes = {"patient", "cross"};
        c.crossViews = {"me_4ch", "me_2ch"};
        c.env.episodeLength = 6;
        c.crossSteps = 9;
        // Steered by the images: brightness of the observation's halves against the goal's.
        auto act = [](const cv::Mat& o, const cv::Mat& g) {
            const int h = o.cols / 2;
            const double l = (cv::mean(o.colRange(0, h))[0] - cv::mean(g.colRange(0, h))[0]) / 40.0;
            const double r = (cv::mean(o.colRange(h, o.cols))[0] - cv::mean(g.colRange(h, g.cols))[0]) / 40.0;
            return std::array<double, 5>{std::clamp(l, -1.0, 1.0), std::clamp(r, -1.0, 1.0), std::clamp(l - r, -1.0, 1.0), 0.3,
                                         std::clamp(-l, -1.0, 1.0)};
        };
        eval::NamedPolicy one{"one at a time", [act](uint64_t, const std::string& view) {
                                  return view == "me_lax" ? eval::PolicyFn() : eval::PolicyFn(act);
                              },
                              false, {}};
        eval::NamedPolicy batched = one;
        batched.name = "batched";
        size_t calls = 0, largest = 0;
        bool uncovered = false;
        batched.batch = [&](const std::vector<std::string>& views, const std::vector<cv::Mat>& obs, const std::vector<cv::Mat>& goals) {
            ++calls;
            largest = std::max(largest, views.size());
            std::vector<std::array<double, 5>> a;
            for (size_t i = 0; i < views.size(); ++i) {
                uncovered = uncovered || views[i] == "me_lax";
                a.push_back(act(obs[i], goals[i]));
            }
            return a;
        };
        const eval::EvalResult r = eval::evaluate(c, {one, batched});
        std::map<std::string, std::vector<const eval::EpisodeRecord*>> byPolicy;
        for (const auto& e : r.episodes) byPolicy[e.policy].push_back(&e);
        const auto& a = byPolicy.at("one at a time");
        const auto& b = byPolicy.at("batched");
        QCOMPARE(a.size(), size_t(3 * 3 + 4 * 3));  // patient goals but ME LAX; the four cross pairs
        QCOMPARE(b.size(), a.size());
        bool moved = false;
        for (size_t i = 0; i < a.size(); ++i) {
            QCOMPARE(b[i]->view, a[i]->view);
            QCOMPARE(b[i]->startView, a[i]->startView);
            QCOMPARE(b[i]->run, a[i]->run);
            QCOMPARE(b[i]->positionMm, a[i]->positionMm);
            QCOMPARE(b[i]->angleDeg, a[i]->angleDeg);
            QCOMPARE(b[i]->reached, a[i]->reached);
            moved = moved || a[i]->positionMm != a[i]->startPositionMm;
        }
        QVERIFY(moved);
        QVERIFY(!uncovered);
        QVERIFY(largest > 1);
        QCOMPARE(calls, size_t(c.crossSteps));  // one chunk: a call per step of its longest episodes
    }

    void theMeterIsReadAtEachEpisodesStartAndEndAndTabled() {
        // A policy with a meter (the trainer's goal-confidence meter of a calibrated model) has
        // it read at the first and the last observation of each of its episodes; the table says
        // what it showed, and how often it said "at the goal" at the end of a miss; the journal
        // keeps the readings, so a resumed evaluation has them without reading again.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 2;
        c.goalTypes = {"patient"};
        c.env.episodeLength = 4;
        auto metered = [](const std::string& name, eval::MeterFn meter) {
            eval::NamedPolicy p = eval::randomPolicy();
            p.name = name;
            p.blind = false;
            p.meter = std::move(meter);
            return p;
        };
        std::atomic<int> reads = 0;
        const std::vector<eval::NamedPolicy> policies = {
            metered("bright", [&reads](const cv::Mat& o, const cv::Mat&) { return ++reads, eval::MeterReading(int(cv::mean(o)[0]) % 4); }),
            metered("sure", [](const cv::Mat&, const cv::Mat&) { return eval::MeterReading::AtGoal; }), eval::stayStillPolicy()};
        const fs::path dir = fs::temp_directory_path() / "tee_test_eval_meter";
        fs::remove_all(dir);
        fs::create_directories(dir);
        eval::EvalJournal journal{(dir / "journal.jsonl").string(), Json::object(), false};
        const eval::EvalResult r = eval::evaluate(c, policies, {}, &journal);
        QCOMPARE(int(reads), 2 * 4 * 2);  // two reads in each of 4 views x 2 runs
        int sureMisses = 0, sureFar = 0;
        std::set<int> brightReadings;
        for (const auto& e : r.episodes) {
            if (e.policy == "stay still") {
                QVERIFY(e.startMeter == eval::MeterReading::None && e.endMeter == eval::MeterReading::None);
                continue;
            }
            QVERIFY(e.startMeter != eval::MeterReading::None && e.endMeter != eval::MeterReading::None);
            if (e.policy == "sure") sureMisses += !e.reached, sureFar += e.positionMm > 15.0 || e.angleDeg > 30.0;
            if (e.policy == "bright") brightReadings.insert(int(e.startMeter)), brightReadings.insert(int(e.endMeter));
        }
        QVERIFY(brightReadings.size() > 1);  // the readings are the meter's, not one constant
        const std::string md = r.markdown();
        QVERIFY2(md.find("### Goal-confidence meter") != std::string::npos, md.c_str());
        auto allOf = [](int n) { return n ? "100 % of " + std::to_string(n) : std::string("–"); };
        const std::string sureRow = "| patient | sure | 0 / 0 / 100 / 0 % | 0 / 0 / 100 / 0 % | " + allOf(sureMisses) + " | " + allOf(sureFar) + " | 8 |";
        QVERIFY2(md.find(sureRow) != std::string::npos, md.c_str());
        QVERIFY(md.find("| patient | bright | ") != std::string::npos);
        QVERIFY(md.find("| patient | stay still | ") == std::string::npos);  // no meter: no row
        QVERIFY(r.csv().find(",at the goal,at the goal,") != std::string::npos);
        // Resumed from the finished journal: the same readings, none read again.
        journal.resume = true;
        reads = 0;
        const eval::EvalResult again = eval::evaluate(c, policies, {}, &journal);
        QCOMPARE(int(reads), 0);
        QCOMPARE(again.episodes.size(), r.episodes.size());
        for (size_t i = 0; i < r.episodes.size(); ++i)
            QVERIFY(again.episodes[i].startMeter == r.episodes[i].startMeter && again.episodes[i].endMeter == r.episodes[i].endMeter);
        // Without a meter the journal is another evaluation's.
        const std::vector<eval::NamedPolicy> unmetered = {metered("bright", {}), metered("sure", {}), eval::stayStillPolicy()};
        const std::string refused = testing::errorOf([&] { eval::evaluate(c, unmetered, {}, &journal); });
        QVERIFY2(refused.find("meters") != std::string::npos, refused.c_str());
        fs::remove_all(dir);
    }

    void aStoppedEvaluationResumesFromItsJournal() {
        // An evaluation stopped mid-way (its journal torn in the last line) and resumed runs
        // only the chunks the journal lacks and ends with the uninterrupted evaluation's
        // episodes; a journal of another evaluation, or no journal, is refused.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 10;
        c.goalTypes = {"patient", "cross"};
        c.crossViews = {"me_4ch", "me_2ch"};  // 40 + 40 episodes (ME 5CH a goal too): three chunks
        c.env.episodeLength = 6;
        c.crossSteps = 9;
        std::atomic<int> episodesRun = 0;  // make() runs on the evaluator's threads
        eval::NamedPolicy steered{"steered", [&episodesRun](uint64_t, const std::string&) {
                                      ++episodesRun;
                                      return eval::PolicyFn([](const cv::Mat& o, const cv::Mat& g) {
                                          const double d = (cv::mean(o)[0] - cv::mean(g)[0]) / 30.0;
                                          return std::array<double, 5>{std::clamp(d, -1.0, 1.0), 0.5, std::clamp(-d, -1.0, 1.0), 0, 0.2};
                                      });
                                  },
                                  false, {}};
        const std::vector<eval::NamedPolicy> policies = {steered, eval::stayStillPolicy()};
        const fs::path dir = fs::temp_directory_path() / "tee_test_eval_journal";
        fs::remove_all(dir);
        fs::create_directories(dir);
        const std::string path = (dir / "journal.jsonl").string();
        eval::EvalJournal journal{path, Json{{"model", "a"}}, false};
        const eval::EvalResult whole = eval::evaluate(c, policies, {}, &journal);
        QCOMPARE(episodesRun, 80);
        const std::string full = readText(path);
        QCOMPARE(int(std::count(full.begin(), full.end(), '\n')), 4);  // the header and three chunks

        auto sameEpisodes = [&](const eval::EvalResult& r) {
            QCOMPARE(r.episodes.size(), whole.episodes.size());
            for (size_t i = 0; i < r.episodes.size(); ++i) {
                const auto &a = r.episodes[i], &b = whole.episodes[i];
                QVERIFY(a.policy == b.policy && a.goalType == b.goalType && a.view == b.view && a.patient == b.patient &&
                        a.startView == b.startView && a.run == b.run);
                QCOMPARE(a.positionMm, b.positionMm);
                QCOMPARE(a.angleDeg, b.angleDeg);
                QCOMPARE(a.startPositionMm, b.startPositionMm);
                QCOMPARE(a.startAngleDeg, b.startAngleDeg);
                QCOMPARE(a.reached, b.reached);
            }
        };
        // Killed while appending the second chunk: half of its line was written.
        const size_t second = full.find('\n', full.find('\n') + 1) + 1, third = full.find('\n', second) + 1;
        std::ofstream(path, std::ios::binary | std::ios::trunc) << full.substr(0, second + (third - second) / 2);
        journal.resume = true;
        episodesRun = 0;
        sameEpisodes(eval::evaluate(c, policies, {}, &journal));
        QCOMPARE(episodesRun, 32 + 16);        // the second and third chunks only
        QVERIFY(readText(path) == full);       // the torn line replaced by the whole one
        episodesRun = 0;
        sameEpisodes(eval::evaluate(c, policies, {}, &journal));
        QCOMPARE(episodesRun, 0);              // finished: nothing to run

        // Another evaluation's journal: refused, naming what differs, and left as it is.
        eval::EvalConfig more = c;
        more.runs = 9;
        const std::string runs = testing::errorOf([&] { eval::evaluate(more, policies, {}, &journal); });
        QVERIFY2(runs.find("another evaluation") != std::string::npos && runs.find("runs 10 -> 9") != std::string::npos, runs.c_str());
        eval::EvalJournal otherModel{path, Json{{"model", "b"}}, true};
        const std::string model = testing::errorOf([&] { eval::evaluate(c, policies, {}, &otherModel); });
        QVERIFY2(model.find("caller.model \"a\" -> \"b\"") != std::string::npos, model.c_str());
        QVERIFY(readText(path) == full);
        bool mismatchType = false;
        try {
            eval::evaluate(more, policies, {}, &journal);
        } catch (const eval::JournalMismatchError&) {
            mismatchType = true;
        }
        QVERIFY(mismatchType);
        // A file that is no journal.
        std::ofstream(path, std::ios::binary | std::ios::trunc) << "{\"x\": 1}\n";
        const std::string notJournal = testing::errorOf([&] { eval::evaluate(c, policies, {}, &journal); });
        QVERIFY2(notJournal.find("not an evaluation journal") != std::string::npos, notJournal.c_str());
        // Not resumed: a new evaluation replaces the journal.
        journal.resume = false;
        episodesRun = 0;
        sameEpisodes(eval::evaluate(c, policies, {}, &journal));
        QCOMPARE(episodesRun, 80);
        QVERIFY(readText(path) == full);
        fs::remove_all(dir);
    }

    void theDefaultGuidanceIsTheOneThatReachesMoreGoals() {
        // Episodes of the two guidances: the one reaching more goals wins; within one in a
        // hundred, the lower mean angle error.
        auto episodes = [](const std::string& policy, int reached, int total, double angleDeg, const std::string& patient) {
            std::vector<eval::EpisodeRecord> v;
            for (int i = 0; i < total; ++i) {
                eval::EpisodeRecord e;
                e.policy = policy;
                e.goalType = i % 2 ? "cross" : "patient";
                e.patient = patient;
                e.angleDeg = angleDeg;
                e.positionMm = 3;
                e.reached = i < reached;
                v.push_back(e);
            }
            return v;
        };
        auto result = [&](int actorReached, double actorDeg, int searchReached, double searchDeg, int hybridReached = 0, double hybridDeg = 0) {
            eval::EvalResult r;
            for (auto part : {episodes("actor", actorReached, 100, actorDeg, "P1"), episodes("critic search", searchReached, 100, searchDeg, "P2"),
                              episodes("stay still", 100, 100, 0.0, "P3"), episodes("hybrid", hybridReached, 100, hybridDeg, "P4")})
                r.episodes.insert(r.episodes.end(), part.begin(), part.end());
            return r;
        };
        using eval::GuidanceMode;
        eval::GuidanceChoice c = eval::chooseGuidance(result(80, 9, 70, 5), "actor", "critic search");
        QVERIFY(c.mode == GuidanceMode::Actor && !c.hybrid);
        QCOMPARE(c.actor.reached, 0.8);
        QCOMPARE(c.critic.reached, 0.7);
        QCOMPARE(c.actor.episodes, 100);
        QCOMPARE(c.patients, 2);  // the other policies' episodes are not counted
        QVERIFY2(c.summary().find("actor") == 0 && c.summary().find("80 %") != std::string::npos, c.summary().c_str());
        QVERIFY(eval::chooseGuidance(result(70, 5, 80, 9), "actor", "critic search").mode == GuidanceMode::Search);
        // A tie in reached goals: the lower angle error.
        QVERIFY(eval::chooseGuidance(result(80, 5, 80, 9), "actor", "critic search").mode == GuidanceMode::Actor);
        QVERIFY(eval::chooseGuidance(result(80, 9, 80, 5), "actor", "critic search").mode == GuidanceMode::Search);
        QVERIFY_THROWS_EXCEPTION(Error, eval::chooseGuidance(result(80, 9, 80, 5), "actor", "crl-ba"));
        // With the hybrid: the most goals reached of the three, a tie to the lower angle error.
        const eval::GuidanceChoice h = eval::chooseGuidance(result(70, 9, 60, 5, 85, 7), "actor", "critic search", "hybrid");
        QVERIFY(h.mode == GuidanceMode::Hybrid && h.hybrid && h.hybrid->reached == 0.85);
        QCOMPARE(h.patients, 3);
        QVERIFY2(h.summary().find("hybrid (validation: 85 % of goals reached vs 70 % with the actor, 60 % with the critic search)") == 0,
                 h.summary().c_str());
        QVERIFY(h.markdown().find("| hybrid (default) | 85 % |") != std::string::npos);
        QVERIFY(eval::chooseGuidance(result(70, 9, 80, 5, 80, 6), "actor", "critic search", "hybrid").mode == GuidanceMode::Search);
        QVERIFY(eval::chooseGuidance(result(70, 9, 80, 7, 80, 6), "actor", "critic search", "hybrid").mode == GuidanceMode::Hybrid);
        QVERIFY(eval::chooseGuidance(result(90, 9, 80, 5, 85, 6), "actor", "critic search", "hybrid").mode == GuidanceMode::Actor);
        QVERIFY_THROWS_EXCEPTION(Error, eval::chooseGuidance(result(70, 9, 80, 7), "actor", "critic search", "hybrids"));
        // The guidances' thresholds for the agent's guideHybrid: the hybrid's is the calibration's "at the goal".
        eval::GoalConfidence cal;
        cal.closerScore = 12.5;
        cal.atGoalScore = 15;
        QCOMPARE(eval::searchFromScore(GuidanceMode::Hybrid, &cal), 15.0);
        QVERIFY(eval::searchFromScore(GuidanceMode::Actor, nullptr) == std::numeric_limits<double>::infinity());
        QVERIFY(eval::searchFromScore(GuidanceMode::Search, nullptr) == -std::numeric_limits<double>::infinity());
        QVERIFY_THROWS_EXCEPTION(Error, eval::searchFromScore(GuidanceMode::Hybrid, nullptr));
        QVERIFY(eval::guidanceModeFromKey("hybrid") == GuidanceMode::Hybrid);
        QVERIFY(testing::errorOf([] { eval::guidanceModeFromKey("both"); }).find("actor, search, hybrid") != std::string::npos);
        // Recorded in a model's extra and read back; a malformed record names the field.
        c.split = "val";
        c.runs = 2;
        const Json extra{{eval::kDefaultGuidanceKey, c.toJson()}};
        const std::optional<eval::GuidanceChoice> back = eval::recordedGuidance(extra, "m.teemodel");
        QVERIFY(back && back->mode == GuidanceMode::Actor && back->critic.reached == 0.7 && back->runs == 2 && back->split == "val");
        QVERIFY(!back->hybrid);  // records without the hybrid (models calibrated before it) still load
        const std::optional<eval::GuidanceChoice> hBack = eval::recordedGuidance(Json{{eval::kDefaultGuidanceKey, h.toJson()}}, "h.teemodel");
        QVERIFY(hBack && hBack->mode == GuidanceMode::Hybrid && hBack->hybrid && hBack->hybrid->reached == 0.85);
        Json noHybrid = h.toJson();
        noHybrid.erase("hybrid");
        QVERIFY(testing::errorOf([&] { eval::GuidanceChoice::fromJson(noHybrid, "h"); }).find("hybrid") != std::string::npos);
        QVERIFY(!eval::recordedGuidance(Json{{"env_steps", 5}}, "m.teemodel"));
        Json bad = extra;
        bad[eval::kDefaultGuidanceKey]["mode"] = "both";
        std::string message = testing::errorOf([&] { eval::recordedGuidance(bad, "m.teemodel"); });
        QVERIFY2(message.find("m.teemodel") != std::string::npos && message.find("mode") != std::string::npos, message.c_str());
        bad = extra;
        bad[eval::kDefaultGuidanceKey]["search"]["reached"] = 1.5;
        message = testing::errorOf([&] { eval::recordedGuidance(bad, "m.teemodel"); });
        QVERIFY2(message.find("reached") != std::string::npos, message.c_str());
    }
};

QTEST_GUILESS_MAIN(TestTraining)
#include "test_trainee.moc"
