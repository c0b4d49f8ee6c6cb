// Curricula (the shipped ones load and their views plan on their patients; bad files are
// refused naming the file, task and field), the attempt scores (kinematic metrics against
// hand-computed values for scripted input sequences), saved goals and guidance stability.
// The evaluation protocol, the goal-confidence calibration and the default-guidance choice
// (core/eval) are tested in tests/core/eval/test_eval.cpp.

#include "common/error.h"
#include "common/resources.h"
#include "env/patient_bank.h"
#include "curriculum/attempt_metrics.h"
#include "curriculum/curriculum.h"
#include "curriculum/custom_goals.h"
#include "curriculum/guidance_stability.h"
#include "views/view_catalogue.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>

#include <QTemporaryDir>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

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
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = tmp.path().toStdString();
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
    }

    void savedGoalsRoundTripAndBadFilesAreRefused() {
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = fs::path(tmp.path().toStdString()) / "goals";  // not there yet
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
        for (int i = 0; i < 8; ++i) s.add(i % 2 ? probe::DofVector{0.8, 0, 0, 0, 0} : probe::DofVector{0, -0.8, 0, 0, 0});
        QCOMPARE(s.reversals(), 0);
        // Only the window counts: steady moves after the oscillation clear it.
        s.reset();
        for (int i = 0; i < 6; ++i) s.add({0, i % 2 ? 0.8 : -0.8, 0, 0, 0});
        QVERIFY(s.reversing());
        for (int i = 0; i < kReversalWindow; ++i) s.add({0, 0.8, 0, 0, 0});
        QVERIFY(!s.reversing());
    }

};

QTEST_GUILESS_MAIN(TestTraining)
#include "test_trainee.moc"
