// End-to-end tests of tee-cli: argument errors, bad files, outputs, NIfTI round trip.

#include "common/time_stamp.h"
#include "progress/progress_db.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "rl/crl_agent.h"
#include "curriculum/custom_goals.h"

#include <opencv2/core.hpp>

#include <QtTest/QtTest>

#include <QDir>
#include <QFile>
#include <QImage>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QProcess>
#include <QTemporaryDir>

using namespace teesim;

namespace {
struct Result {
    int code;
    QString out, err;
};

Result run_(const QStringList& args, const QProcessEnvironment& env = QProcessEnvironment::systemEnvironment());
Result run(const QStringList& args) { return run_(args); }
Result run_(const QStringList& args, const QProcessEnvironment& env) {
    QProcess p;
    p.setProcessEnvironment(env);
    p.start(TEE_CLI_PATH, args);
    p.waitForFinished(600000);
    return {p.exitStatus() == QProcess::NormalExit ? p.exitCode() : -1, QString::fromUtf8(p.readAllStandardOutput()),
            QString::fromUtf8(p.readAllStandardError())};
}

QByteArray readAll(const QString& path) {
    QFile f(path);
    return f.open(QIODevice::ReadOnly) ? f.readAll() : QByteArray();
}
} // namespace

class TestCli : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void badArgumentsGiveUsageAndExitCode2() {
        for (const QStringList& args : {QStringList{}, QStringList{"nonsense"}, QStringList{"simulate", "--bogus"},
                                        QStringList{"simulate", "--view", "me_4ch", "--size", "10x10"},
                                        QStringList{"simulate", "--view", "me_4ch", "--size", "big"},
                                        QStringList{"simulate", "--view", "me_4ch", "--state", "1,2,3,4,5"},
                                        QStringList{"simulate", "--state", "1,2,x,4,5"},
                                        QStringList{"simulate", "--view"},
                                        QStringList{"simulate", "--view", "me_4ch", "--phase", "1.5"},
                                        QStringList{"simulate", "--view", "me_4ch", "--phase", "systole"},
                                        QStringList{"simulate", "--view", "me_4ch", "--heart-rate", "200"},
                                        QStringList{"simulate", "--view", "me_4ch", "--ef", "95"},
                                        QStringList{"simulate", "--view", "me_4ch", "--frames", "10"},
                                        QStringList{"simulate", "--view", "me_4ch", "--cine", "--keyframes", "1"},
                                        QStringList{"simulate", "--view", "me_4ch", "--depth", "300"},
                                        QStringList{"simulate", "--view", "me_4ch", "--frequency", "6"},
                                        QStringList{"simulate", "--view", "me_4ch", "--sector-width", "120"},
                                        QStringList{"simulate", "--view", "me_4ch", "--tgc", "1,2,3"},
                                        QStringList{"simulate", "--view", "me_4ch", "--tgc", "0,0,0,0,0,0,0,30"},
                                        QStringList{"bench", "--seconds", "-1"}, QStringList{"bench", "--polar-grid", "fine"},
                                        QStringList{"cohort"},
                                        QStringList{"cohort", "frobnicate"}, QStringList{"cohort", "export"},
                                        QStringList{"average", "--out", "x.teemodel"},
                                        QStringList{"train", "--out", "x", "--start-views", "me_4ch,me_5ch"},
                                        QStringList{"train", "--out", "x", "--start-views", "me_9ch"},
                                        QStringList{"train", "--out", "x", "--extra-start-views", "me_5ch", "--extra-start-share", "0.3"},
                                        QStringList{"train", "--out", "x", "--extra-start-share", "0.3"},
                                        QStringList{"train", "--out", "x", "--extra-start-views", "me_laa", "--extra-start-share", "1.5"},
                                        QStringList{"train", "--out", "x", "--extra-start-ramp", "1000"}}) {
            const Result r = run(args);
            QVERIFY2(r.code == 2, qPrintable(args.join(' ') + " -> " + QString::number(r.code) + " " + r.err));
            QVERIFY2(r.err.contains("usage") || r.out.contains("usage"), qPrintable(args.join(' ')));
        }
    }

    void everySubcommandHasHelp() {
        for (const char* cmd : {"simulate", "plan", "cohort", "train", "eval", "average", "bench", "calibrate", "goals"}) {
            const Result r = run({cmd, "--help"});
            QCOMPARE(r.code, 0);
            QVERIFY(r.out.startsWith("usage: tee-cli"));
        }
    }

    void badFilesGiveAOneLineErrorNamingTheFile() {
        QTemporaryDir dir;
        const QString missing = dir.filePath("missing.nii.gz");
        Result r = run({"simulate", "--nifti", missing, "--view", "me_4ch", "--out", dir.path()});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains(missing));
        QCOMPARE(r.err.trimmed().count('\n'), 0);
        const QString garbage = dir.filePath("garbage.nii");
        QFile f(garbage);
        QVERIFY(f.open(QIODevice::WriteOnly));
        f.write(QByteArray(1000, 'z'));
        f.close();
        r = run({"plan", "--nifti", garbage});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains(garbage));
        r = run({"simulate", "--patient", "P99999", "--view", "me_4ch", "--out", dir.path()});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains("P99999"));
    }

    void simulateWritesImagesAndPose() {
        QTemporaryDir dir;
        const Result r = run({"simulate", "--view", "me_4ch", "--size", "160x128", "--out", dir.path()});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QImage b(dir.filePath("me_4ch_bmode.png")), l(dir.filePath("me_4ch_labels.png"));
        QCOMPARE(b.size(), QSize(160, 128));
        QCOMPARE(l.size(), QSize(160, 128));
        QVERIFY(QFile::exists(dir.filePath("me_4ch_overlay.png")));
        const QJsonObject j = QJsonDocument::fromJson(readAll(dir.filePath("me_4ch.json"))).object();
        QCOMPARE(j["view"].toString(), QString("me_4ch"));
        QVERIFY(j["state"].toObject()["omniplane_deg"].toDouble() <= 20.0);
        QCOMPARE(j["image"].toObject()["width"].toInt(), 160);
        // The label image holds the four chambers (IDs 3..6).
        QSet<int> ids;
        const QImage g = l.convertToFormat(QImage::Format_Grayscale8);
        for (int y = 0; y < g.height(); ++y)
            for (int x = 0; x < g.width(); ++x) ids.insert(g.pixelColor(x, y).red());
        for (int id : {3, 4, 5, 6}) QVERIFY2(ids.contains(id), qPrintable(QString("label %1 missing").arg(id)));
    }

    void simulateShowsAPhaseAndALoopOfTheCycle() {
        QTemporaryDir dir;
        Result r = run({"simulate", "--view", "me_4ch", "--size", "128x128", "--out", dir.filePath("ed")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        r = run({"simulate", "--view", "me_4ch", "--size", "128x128", "--phase", "es", "--out", dir.filePath("es")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QJsonObject heart = QJsonDocument::fromJson(readAll(dir.filePath("es/me_4ch.json"))).object()["heart"].toObject();
        const double es = heart["phase"].toDouble();
        QVERIFY2(es > 0.3 && es < 0.45, qPrintable(QString::number(es)));
        QCOMPARE(heart["keyframe_phase"].toDouble(), es);  // end-systole is a keyframe
        QVERIFY(heart["parameters"].toObject()["ejection_fraction"].toDouble() > 0.5);
        // The LV (label 5) is smaller at end-systole.
        auto lvPixels = [&](const QString& path) {
            const QImage g = QImage(path).convertToFormat(QImage::Format_Grayscale8);
            int n = 0;
            for (int y = 0; y < g.height(); ++y)
                for (int x = 0; x < g.width(); ++x) n += g.pixelColor(x, y).red() == 5;
            return n;
        };
        const int lvEd = lvPixels(dir.filePath("ed/me_4ch_labels.png")), lvEs = lvPixels(dir.filePath("es/me_4ch_labels.png"));
        QVERIFY2(lvEs < 0.8 * lvEd, qPrintable(QString("%1 -> %2").arg(lvEd).arg(lvEs)));
        // A loop of one cycle at 90 bpm in 10 frames: 67 ms each, an animated PNG.
        r = run({"simulate", "--view", "me_4ch", "--size", "96x96", "--cine", "--frames", "10", "--heart-rate", "90", "--out",
                 dir.filePath("cine")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QJsonObject cine =
            QJsonDocument::fromJson(readAll(dir.filePath("cine/me_4ch.json"))).object()["heart"].toObject()["cine"].toObject();
        QCOMPARE(cine["frames"].toInt(), 10);
        QCOMPARE(cine["frame_ms"].toInt(), 67);
        const QByteArray png = readAll(dir.filePath("cine/me_4ch_cine.png"));
        QVERIFY(png.startsWith("\x89PNG"));
        QVERIFY(png.contains("acTL"));
        QCOMPARE(int(png.count("fcTL")), 10);
        QCOMPARE(QImage(dir.filePath("cine/me_4ch_cine.png")).size(), QSize(96, 96));  // a viewer without APNG shows the first frame
    }

    void simulateTakesTheMachinesKnobs() {
        // A shallower, narrower sector at 7 MHz with the far pots up: recorded, with its frame rate.
        QTemporaryDir dir;
        const Result r = run({"simulate", "--view", "me_4ch", "--size", "96x96", "--depth", "100", "--sector-width", "60", "--frequency", "7",
                              "--gain", "5", "--dynamic-range", "45", "--tgc", "0,0,0,0,0,0,5,10", "--out", dir.path()});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QJsonObject image = QJsonDocument::fromJson(readAll(dir.filePath("me_4ch.json"))).object()["image"].toObject();
        QCOMPARE(image["depth_mm"].toDouble(), 100.0);
        QCOMPARE(image["sector_angle_deg"].toDouble(), 60.0);
        const QJsonObject knobs = image["imaging"].toObject();
        QCOMPARE(knobs["frequency_mhz"].toDouble(), 7.0);
        QCOMPARE(knobs["gain_db"].toDouble(), 5.0);
        QCOMPARE(knobs["dynamic_range_db"].toDouble(), 45.0);
        QCOMPARE(knobs["tgc_bands_db"].toArray().at(7).toDouble(), 10.0);
        // 86 lines of 100 mm each: 1540 m/s / (2 x 0.1 m x 86) = 90 Hz.
        QVERIFY2(std::abs(knobs["frame_rate_hz"].toDouble() - 1540e3 / (2 * 100.0 * 86)) < 1e-6, qPrintable(QString::number(knobs["frame_rate_hz"].toDouble())));
    }

    void explicitStateRenders() {
        QTemporaryDir dir;
        const Result r = run({"simulate", "--state", "70,0,30,-10,0", "--size", "64x64", "--out", dir.path()});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(QFile::exists(dir.filePath("state_bmode.png")));
        const QJsonObject j = QJsonDocument::fromJson(readAll(dir.filePath("state.json"))).object();
        QCOMPARE(j["state"].toObject()["omniplane_deg"].toDouble(), 30.0);
    }

    void niftiRoundTripGivesTheSameImages() {
        QTemporaryDir dir;
        const QString nifti = dir.filePath("p.nii.gz");
        Result r = run({"cohort", "export", "--out", nifti});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        r = run({"simulate", "--view", "me_lax", "--size", "128x128", "--out", dir.filePath("a")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        r = run({"simulate", "--nifti", nifti, "--view", "me_lax", "--size", "128x128", "--out", dir.filePath("b")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        for (const char* name : {"me_lax_bmode.png", "me_lax_labels.png"}) {
            const QByteArray a = readAll(dir.filePath(QString("a/") + name)), b = readAll(dir.filePath(QString("b/") + name));
            QVERIFY(!a.isEmpty());
            QVERIFY2(a == b, name);
        }
    }

    void totalSegmentatorExportImportsWithOrigins() {
        // The TotalSegmentator round trip from the command line: export, info with where each
        // structure came from, a refusal for a foreign map, and the option checks.
        QTemporaryDir dir;
        const QString seg = dir.filePath("seg"), ct = dir.filePath("ct.nii.gz");
        Result r = run({"cohort", "export", "--format", "totalsegmentator", "--no-extras", "--out", seg, "--ct-out", ct});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(QFile::exists(seg + "/total/heart.nii.gz") && QFile::exists(seg + "/heartchambers_highres/heart_atrium_left.nii.gz"));
        QVERIFY(!QFile::exists(seg + "/tee_extras"));
        r = run({"cohort", "info", "--nifti", seg + "/total," + seg + "/heartchambers_highres", "--ct", ct});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY2(r.out.contains("file total/esophagus.nii.gz") && r.out.contains("derived: annulus and closed leaflets") &&
                     r.out.contains("with CT intensities"),
                 qPrintable(r.out));
        QVERIFY(r.err.contains("warning: ") && r.err.contains("empty mask"));
        // The CT alone, the total task alone, the CT given as labels: exit 1, one line each.
        for (const QStringList& args : {QStringList{"plan", "--ct", ct}, QStringList{"plan", "--nifti", seg + "/total"},
                                        QStringList{"plan", "--nifti", ct}}) {
            r = run(args);
            QVERIFY2(r.code == 1, qPrintable(args.join(' ') + " -> " + r.err));
            QVERIFY2(r.err.trimmed().count('\n') == 0 || r.err.contains("warning: "), qPrintable(r.err));
            QVERIFY2(r.err.contains("TotalSegmentator") || r.err.contains("heartchambers_highres"), qPrintable(r.err));
        }
        for (const QStringList& args : {QStringList{"plan", "--labels", "total"}, QStringList{"cohort", "export", "--format", "dicom", "--out", seg},
                                        QStringList{"cohort", "list", "--nifti", seg}, QStringList{"plan", "--nifti", seg, "--voxel-mm", "9"}}) {
            r = run(args);
            QVERIFY2(r.code == 2, qPrintable(args.join(' ') + " -> " + QString::number(r.code) + " " + r.err));
        }
    }

    void tinyTrainThenEvalSmokeRun() {
        QTemporaryDir dir;
        const QString run = dir.filePath("run");
        Result r = run_({"train", "--out", run, "--patients", "2", "--steps", "64", "--envs", "2", "--batch", "16",
                         "--episode-length", "8", "--learning-starts", "16", "--log-every", "32", "--checkpoint-every", "32"});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(r.out.contains("steps 64/64"));
        // libtorch's OpenMP threads sleep while idle unless the user chose a policy.
        QVERIFY2(r.out.contains("OpenMP wait policy: PASSIVE (tee-cli's default") == !qEnvironmentVariableIsSet("OMP_WAIT_POLICY"),
                 qPrintable(r.out));
        QVERIFY(QFile::exists(run + "/model.teemodel") && QFile::exists(run + "/learning_curve.png"));
        // A second run into the same folder is refused; --resume of a finished run is a no-op.
        r = run_({"train", "--out", run, "--steps", "64"});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains("--resume"));
        QProcessEnvironment active = QProcessEnvironment::systemEnvironment();
        active.insert("OMP_WAIT_POLICY", "ACTIVE");  // the user's choice stands
        r = run_({"train", "--resume", run}, active);
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY2(r.out.contains("OpenMP wait policy: ACTIVE (OMP_WAIT_POLICY)"), qPrintable(r.out));
        // A resumed run keeps its settings: the options that started it may be given again,
        // one that would change them is refused (exit 2, naming the field and the config), the
        // snapshot options are recorded in its config.
        const QByteArray configBefore = readAll(run + "/config.json");
        r = run_({"train", "--resume", run, "--patients", "2", "--steps", "128", "--envs", "2"});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("total_steps 64 -> 128") && r.err.contains("config.json") && !r.err.contains("num_envs"), qPrintable(r.err));
        r = run_({"train", "--resume", run, "--patients", "2", "--steps", "64", "--envs", "2", "--batch", "16", "--episode-length", "8"});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        r = run_({"train", "--resume", run, "--snapshot-every", "-5"});
        QCOMPARE(r.code, 2);
        QVERIFY(readAll(run + "/config.json") == configBefore);
        r = run_({"train", "--resume", run, "--snapshot-every", "32", "--snapshot-from", "64"});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(readAll(run + "/config.json").contains("\"snapshot_every_steps\": 32"));
        // A learning-rate decay that would have started before the run's 64 steps is refused
        // (exit 2, the config as it was), and so is a final fraction outside (0, 1].
        const QByteArray configWithSnapshots = readAll(run + "/config.json");
        r = run_({"train", "--resume", run, "--lr-decay-from", "32"});
        QVERIFY2(r.code == 2 && r.err.contains("before it starts") && r.err.contains("at 64 steps"), qPrintable(r.err));
        r = run_({"train", "--resume", run, "--lr-decay-from", "32", "--lr-final", "0"});
        QVERIFY2(r.code == 2 && r.err.contains("lr_final_fraction"), qPrintable(r.err));
        // Refused together with a snapshot change: nothing of either is written.
        r = run_({"train", "--resume", run, "--snapshot-every", "16", "--lr-decay-from", "32"});
        QVERIFY2(r.code == 2 && r.err.contains("before it starts"), qPrintable(r.err));
        r = run_({"train", "--resume", run, "--lr-final", "0.5"});
        QVERIFY2(r.code == 2 && r.err.contains("--lr-decay-from"), qPrintable(r.err));
        QVERIFY(readAll(run + "/config.json") == configWithSnapshots);
        // --refill-replay belongs to --resume.
        r = run_({"train", "--out", dir.filePath("other"), "--refill-replay"});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("--refill-replay goes with --resume"), qPrintable(r.err));
        QVERIFY(!QFile::exists(dir.filePath("other")));
        const QString ev = dir.filePath("eval");
        r = run_({"eval", "--model", run + "/model.teemodel", "--patients", "1", "--runs", "1", "--goals", "patient,5ch",
                  "--out", ev});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        for (const char* p : {"crl-ba", "stay still", "random"}) QVERIFY(r.out.contains(QString("| ") + p + " |"));
        QVERIFY(QFile::exists(ev + "/results.md") && QFile::exists(ev + "/episodes.csv"));
        QVERIFY(QFile::exists(ev + "/errors_patient_position.png"));
        // View to view: every ordered pair of the given views, ME 5CH as a goal only, a table per pair.
        const QString cross = dir.filePath("cross");
        r = run_({"eval", "--model", run + "/model.teemodel", "--patients", "1", "--runs", "1", "--goals", "cross", "--cross-views",
                  "me_4ch,me_2ch", "--cross-steps", "4", "--out", cross});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(r.out.contains("### View to view, per pair"));
        for (const char* pair : {"| me_4ch | me_2ch | crl-ba |", "| me_2ch | me_4ch | crl-ba |", "| me_4ch | me_5ch | crl-ba |",
                                 "| me_2ch | me_5ch | stay still |"})
            QVERIFY2(r.out.contains(pair), pair);
        QVERIFY(!r.out.contains("| me_5ch | me_4ch |"));
        QCOMPARE(QString(readAll(cross + "/episodes.csv")).count(",cross,"), 4 * 3);
        // The same command resumed takes every episode from the journal; a changed one is refused.
        const QByteArray episodes = readAll(cross + "/episodes.csv");
        const QStringList crossArgs = {"eval", "--model", run + "/model.teemodel", "--patients", "1", "--runs", "1", "--goals", "cross",
                                       "--cross-views", "me_4ch,me_2ch", "--out", cross, "--resume"};
        r = run_(crossArgs + QStringList{"--cross-steps", "4"});
        QVERIFY2(r.code == 0 && r.out.contains("resumed 4 of 4 episodes"), qPrintable(r.out + r.err));
        QVERIFY(readAll(cross + "/episodes.csv") == episodes);
        r = run_(crossArgs + QStringList{"--cross-steps", "5"});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("another evaluation") && r.err.contains("cross_steps 4 -> 5"), qPrintable(r.err));
        r = run_({"eval", "--goals", "cross", "--cross-views", "me_5ch,me_4ch", "--out", cross});
        QCOMPARE(r.code, 2);
        QVERIFY(r.err.contains("goal only"));
        // Unknown goal types: exit 2 with the valid ones listed.
        r = run_({"eval", "--model", run + "/model.teemodel", "--goals", "patient,views", "--out", cross});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("'views'") && r.err.contains("cross, bookmarks, random or custom"), qPrintable(r.err));
        // Custom goals: the trainer's saved goals file; goals with a pose are run on their
        // patient, image-only goals are listed as not evaluated.
        {
            curriculum::CustomGoals goals;
            goals.path = dir.filePath("goals/goals.json").toStdString();
            cv::Mat img(64, 64, CV_8UC1);
            cv::randu(img, 0, 255);
            curriculum::CustomGoal g;
            g.name = "bookmark";
            g.patient = "P006";
            g.pose = probe::ProbeState{40, 10, 30, 5, 0};
            curriculum::addCustomGoal(goals, g, img);
            curriculum::CustomGoal atView = g;  // a protocol bookmark (tee-cli goals): tabled under its view
            atView.name = "ME 2CH P006";
            atView.view = "me_2ch";
            curriculum::addCustomGoal(goals, atView, img);
            curriculum::CustomGoal shot;
            shot.name = "screenshot";
            curriculum::addCustomGoal(goals, shot, img);
        }
        const QString custom = dir.filePath("custom");
        r = run_({"eval", "--model", run + "/model.teemodel", "--runs", "2", "--goals", "custom", "--goal-file",
                  dir.filePath("goals/goals.json"), "--out", custom});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY2(r.out.contains("Custom goals") && r.out.contains("| crl-ba |"), qPrintable(r.out));
        QVERIFY2(r.out.contains("Not evaluated") && r.out.contains("screenshot"), qPrintable(r.out));
        QCOMPARE(QString(readAll(custom + "/episodes.csv")).count(",custom,bookmark,"), 2 * 3);
        QCOMPARE(QString(readAll(custom + "/episodes.csv")).count(",custom,me_2ch,P006,ME 2CH P006,"), 2 * 3);
        QVERIFY2(r.out.contains("| custom | me_2ch | crl-ba |"), qPrintable(r.out));
        r = run_({"eval", "--goals", "custom", "--out", custom});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("--goal-file"), qPrintable(r.err));
        r = run_({"eval", "--goals", "custom", "--goal-file", ev + "/results.md", "--out", custom});
        QCOMPARE(r.code, 1);
        QVERIFY2(r.err.contains("results.md"), qPrintable(r.err));
        // Calibrating the goal-confidence meter writes it into a copy of the model.
        const QString calibrated = dir.filePath("calibrated.teemodel");
        r = run_({"calibrate", "--model", run + "/model.teemodel", "--patients", "1", "--samples", "4", "--out", calibrated});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY2(r.out.contains("| at the goal |") && r.out.contains("Thresholds"), qPrintable(r.out));
        const Json extra = rl::ModelInfo::read(calibrated.toStdString()).extra;
        const eval::GoalConfidence conf = eval::GoalConfidence::fromJson(extra.at(eval::kGoalConfidenceKey), "calibrated");
        QCOMPARE(conf.split, std::string("val"));
        QVERIFY(conf.samples > 0 && conf.closerScore <= conf.atGoalScore);
        QVERIFY(extra.contains("train_config"));  // the rest of the header kept
        // ... with the trainer's unsure rule fitted on the view-to-view starts, or, where they
        // cannot fit one (all reached or all missed), the quantile rule kept and said so.
        const bool fitted = r.out.contains("the trainer's unsure rule: unsure when ");
        QVERIFY2(fitted || r.out.contains("no unsure rule fitted"), qPrintable(r.out));
        QCOMPARE(conf.unsureRule.has_value(), fitted);
        QVERIFY(!rl::ModelInfo::read((run + "/model.teemodel").toStdString()).extra.contains(eval::kGoalConfidenceKey));
        // ... and the default guidance chosen on the same patients' episodes, by the rule.
        QVERIFY2(r.out.contains("default guidance: ") && r.out.contains("| critic search"), qPrintable(r.out));
        const std::optional<eval::GuidanceChoice> choice = eval::recordedGuidance(extra, "calibrated");
        QVERIFY(choice && choice->actor.episodes > 0 && choice->actor.episodes == choice->critic.episodes);
        QVERIFY(choice->hybrid && choice->hybrid->episodes == choice->actor.episodes);
        // ... and where that guidance reaches each kind of goal (the trainer's "guidance not
        // available"): every library view as a bookmark, Template goals, random poses.
        QVERIFY2(r.out.contains("where the default guidance reaches the goal"), qPrintable(r.out));
        QVERIFY(conf.reach && conf.reach->goals.count("me_4ch") && conf.reach->goals.count(eval::kTemplateGoalKey) &&
                conf.reach->goals.count(eval::kRandomGoalKey) && conf.reach->goals.size() >= 20);
        QCOMPARE(conf.reach->guidance, std::string(choice->modeName()));
        // --reach-only measures it again and keeps the rest; a model without a calibration is refused.
        const QString reachOnly = dir.filePath("reach-only.teemodel");
        {
            Result again = run_({"calibrate", "--model", calibrated, "--patients", "1", "--reach-only", "--out", reachOnly});
            QVERIFY2(again.code == 0, qPrintable(again.err));
            const Json kept = rl::ModelInfo::read(reachOnly.toStdString()).extra;
            QCOMPARE(kept.at(eval::kGoalConfidenceKey).dump(), extra.at(eval::kGoalConfidenceKey).dump());  // same patients, same episodes
            QCOMPARE(kept.at(eval::kDefaultGuidanceKey), extra.at(eval::kDefaultGuidanceKey));
            again = run_({"calibrate", "--model", run + "/model.teemodel", "--reach-only", "--out", reachOnly});
            QVERIFY2(again.code == 2 && again.err.contains("has none"), qPrintable(again.err));
        }
        QVERIFY2(r.out.contains("| hybrid"), qPrintable(r.out));
        QCOMPARE(choice->patients, 1);
        {
            // The rule, applied to the three recorded scores.
            const eval::GuidanceScore* best = &choice->actor;
            eval::GuidanceMode expected = eval::GuidanceMode::Actor;
            for (const auto& [m, s] : {std::pair{eval::GuidanceMode::Search, &choice->critic}, std::pair{eval::GuidanceMode::Hybrid, &*choice->hybrid}}) {
                const bool tie = std::abs(s->reached - best->reached) <= eval::kGuidanceTieShare;
                if ((!tie && s->reached > best->reached) || (tie && s->angleDeg <= best->angleDeg)) best = s, expected = m;
            }
            QVERIFY(choice->mode == expected);
        }
        // Navigate follows the recorded choice unless told otherwise.
        {
            const std::string src = calibrated.toStdString(), actorFirst = dir.filePath("actor-first.teemodel").toStdString();
            rl::CrlAgent a(rl::AgentConfig::fromJson(rl::ModelInfo::read(src).header.at("config"), "c"), "cpu", 0);
            Json e = a.load(src, true);
            e[eval::kDefaultGuidanceKey]["mode"] = "actor";
            a.saveModel(actorFirst, e);
            for (const auto& [flag, guide] : std::vector<std::pair<QString, QString>>{
                     {"", "the policy's actor"}, {"--search", "the policy's critic search"}, {"--hybrid", "the policy's hybrid"}}) {
                QStringList args{"navigate", "--view", "me_4ch", "--goal", "me_2ch", "--steps", "2", "--model", QString::fromStdString(actorFirst)};
                if (!flag.isEmpty()) args << flag;
                r = run_(args);
                QVERIFY2(r.code == 0 && r.out.contains("| " + guide + " ("), qPrintable(r.out + r.err));
            }
            r = run_({"navigate", "--view", "me_4ch", "--goal", "me_2ch", "--actor", "--search", "--model", QString::fromStdString(actorFirst)});
            QCOMPARE(r.code, 2);
            // The hybrid needs a calibration: refused for the uncalibrated model, naming the remedy.
            r = run_({"navigate", "--view", "me_4ch", "--goal", "me_2ch", "--hybrid", "--model", run + "/model.teemodel"});
            QVERIFY2(r.code == 2 && r.err.contains("tee-cli calibrate"), qPrintable(r.err));
            r = run_({"eval", "--model", run + "/model.teemodel", "--guidance", "hybrid", "--patients", "1", "--runs", "1", "--goals", "5ch",
                      "--out", dir.filePath("hybrid-uncal")});
            QVERIFY2(r.code == 2 && r.err.contains("tee-cli calibrate"), qPrintable(r.err));
            r = run_({"eval", "--model", calibrated, "--guidance", "actor,both", "--patients", "1", "--runs", "1", "--goals", "5ch",
                      "--out", dir.filePath("hybrid-bad")});
            QVERIFY2(r.code == 2 && r.err.contains("actor, search, hybrid"), qPrintable(r.err));
            // Calibrated: the hybrid's row beside the search's, on the same episodes.
            r = run_({"eval", "--model", calibrated, "--guidance", "search,hybrid", "--patients", "1", "--runs", "1", "--goals", "5ch",
                      "--out", dir.filePath("hybrid-eval")});
            QVERIFY2(r.code == 0 && r.out.contains("| crl-ba + hybrid |") && r.out.contains("| crl-ba + critic search |") &&
                         !r.out.contains("| crl-ba |"),
                     qPrintable(r.out + r.err));
            // ... with what the calibrated model's meter showed, per row and in episodes.csv;
            // the uncalibrated model has no meter to read.
            QVERIFY2(r.out.contains("### Goal-confidence meter") && r.out.contains("| 5ch | crl-ba + hybrid | "), qPrintable(r.out));
            const QStringList rows = QString(readAll(dir.filePath("hybrid-eval") + "/episodes.csv")).split('\n', Qt::SkipEmptyParts);
            QVERIFY(rows.front().endsWith(",reached,start_meter,end_meter,start_goal_score,start_hold_score,start_actor_score,start_mean_score,taught_way"));
            for (const QString& row : rows.mid(1)) {
                const QStringList f = row.split(',');
                const bool model = f[0].startsWith("crl-ba");
                for (const QString& m : {f[11], f[12]})
                    QVERIFY2(model ? QStringList({"far", "closer", "at the goal", "unsure"}).contains(m) : m.isEmpty(), qPrintable(row));
            }
            r = run_({"eval", "--model", run + "/model.teemodel", "--patients", "1", "--runs", "1", "--goals", "5ch", "--out", dir.filePath("uncal-eval")});
            QVERIFY2(r.code == 0 && !r.out.contains("Goal-confidence meter"), qPrintable(r.out + r.err));
        }
        // --guidance-runs 0 keeps the recorded choice.
        r = run_({"calibrate", "--model", calibrated, "--patients", "1", "--samples", "4", "--guidance-runs", "0", "--out", dir.filePath("again.teemodel")});
        QVERIFY2(r.code == 0 && !r.out.contains("default guidance: "), qPrintable(r.out + r.err));
        QCOMPARE(rl::ModelInfo::read(dir.filePath("again.teemodel").toStdString()).extra.at(eval::kDefaultGuidanceKey),
                 extra.at(eval::kDefaultGuidanceKey));
        // A model of another anatomy version: warned about, and its rows are marked.
        {
            const std::string src = (run + "/model.teemodel").toStdString(), old = dir.filePath("v1.teemodel").toStdString();
            rl::CrlAgent a(rl::AgentConfig::fromJson(rl::ModelInfo::read(src).header.at("config"), "c"), "cpu", 0);
            Json e = a.load(src, true);
            e["train_config"]["anatomy_version"] = 1;
            a.saveModel(old, e);
        }
        r = run_({"eval", "--model", dir.filePath("v1.teemodel"), "--patients", "1", "--runs", "1", "--goals", "5ch", "--out",
                  dir.filePath("v1eval")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY2(r.err.contains("warning") && r.out.contains("| crl-ba (anatomy v1) |"), qPrintable(r.out + r.err));
        r = run_({"calibrate", "--model", ev + "/results.md"});
        QCOMPARE(r.code, 1);
        r = run_({"calibrate"});
        QCOMPARE(r.code, 2);
        // A file that is not a model is refused with its name.
        r = run_({"eval", "--model", ev + "/results.md", "--out", ev});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains("results.md"));

        // A per-view SAC baseline: trained for one view, evaluated on that view's goals only,
        // in the same tables as the goal-conditioned model.
        const QString sac = dir.filePath("sac");
        r = run_({"train", "--preset", "sac", "--out", sac, "--patients", "2", "--steps", "64", "--envs", "2", "--batch", "16",
                  "--episode-length", "8", "--learning-starts", "16", "--log-every", "32", "--checkpoint-every", "32"});
        QCOMPARE(r.code, 2);  // no --view
        QVERIFY(r.err.contains("view"));
        r = run_({"train", "--preset", "sac", "--view", "me_lax", "--out", sac, "--patients", "2", "--steps", "64", "--envs", "2",
                  "--batch", "16", "--episode-length", "8", "--learning-starts", "16", "--log-every", "32", "--checkpoint-every", "32"});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QString ev2 = dir.filePath("eval2");
        r = run_({"eval", "--model", run + "/model.teemodel", "--baselines", sac + "/model.teemodel", "--patients", "1", "--runs",
                  "2", "--goals", "patient,5ch", "--out", ev2});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(r.out.contains("| sac | "));
        // No ME 5CH model: no sac row in that table (nor an empty one).
        const qsizetype from = r.out.indexOf("### ME 5CH"), to = r.out.indexOf("###", from + 3);
        const QString fiveCh = r.out.mid(from, to - from);
        QVERIFY(from >= 0 && to > from && fiveCh.contains("| crl-ba |") && !fiveCh.contains("| sac |"));
        QVERIFY(r.out.contains("evaluated sac: 2 episodes"));       // me_lax only
        QVERIFY(r.out.contains("evaluated crl-ba: 10 episodes"));   // all four views and ME 5CH
        QVERIFY(r.out.contains("| patient | me_lax | sac |"));
        QVERIFY(!r.out.contains("| patient | me_4ch | sac |"));
        // A baseline passed as the goal-conditioned model is refused with a hint.
        r = run_({"eval", "--model", sac + "/model.teemodel", "--out", ev2});
        QCOMPARE(r.code, 2);
        QVERIFY(r.err.contains("--baselines"));

        // Weight averaging of a run's checkpoint and model; two models in one table, one row each.
        const QString avg = dir.filePath("avg.teemodel");
        r = run_({"average", "--out", avg, run + "/checkpoint.teemodel", run + "/model.teemodel"});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(r.out.contains("averaged 2 models"));
        r = run_({"average", "--out", avg, run + "/model.teemodel", sac + "/model.teemodel"});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains(sac + "/model.teemodel: its config differs"));
        r = run_({"eval", "--model", run + "/model.teemodel," + avg, "--patients", "1", "--runs", "1", "--goals", "patient",
                  "--out", ev2});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        QVERIFY(r.out.contains("| crl-ba [model] |") && r.out.contains("| crl-ba [avg] |"));
    }

    void planAndCohortPrintTables() {
        Result r = run({"plan"});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        // Every view of the library, under its group, each with its status; the JSON too.
        for (const char* g : {"**mid-oesophageal**", "**transgastric**", "**aortic**"}) QVERIFY(r.out.contains(g));
        QTemporaryDir dir;
        r = run({"plan", "--json", dir.filePath("plan.json")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QJsonArray rows = QJsonDocument::fromJson(readAll(dir.filePath("plan.json"))).object()["views"].toArray();
        QCOMPARE(rows.size(), 22);
        for (const auto& row : rows) {
            const QJsonObject o = row.toObject();
            QVERIFY2(r.out.contains("| " + o["name"].toString() + " |"), qPrintable(o["name"].toString()));
            QCOMPARE(o["status"].toString(), QString("ok"));
            QVERIFY(o.contains("state") && o.contains("group"));
        }
        r = run({"cohort", "list", "--split", "test"});
        QCOMPARE(r.code, 0);
        QCOMPARE(r.out.count(" test\n"), 140);
        r = run({"cohort", "list", "--cohort", "laa"});
        QCOMPARE(r.code, 0);
        QCOMPARE(r.out.count(" train\n"), 21);
    }

    void goalsWritesAProtocolOfBookmarksAtPlannedViews() {
        QTemporaryDir dir;
        const QString file = dir.filePath("protocol/goals.json");
        Result r = run({"goals", "--out", file, "--patients", "1", "--views", "me_laa,TG Mid SAX"});
        QVERIFY2(r.code == 0 && r.out.contains("2 goals on 1 patients"), qPrintable(r.out + r.err));
        // The trainer's format, read as eval reads it: each goal at its view's planned pose on the
        // split's first patient, with a saved-goal-sized image.
        const curriculum::CustomGoals goals = curriculum::loadCustomGoals(file.toStdString());
        QCOMPARE(int(goals.goals.size()), 2);
        r = run({"plan", "--json", dir.filePath("plan.json")});
        QVERIFY2(r.code == 0, qPrintable(r.err));
        const QJsonObject plan = QJsonDocument::fromJson(readAll(dir.filePath("plan.json"))).object();
        std::map<std::string, QJsonObject> planned;
        for (const auto& row : plan["views"].toArray()) planned[row.toObject()["name"].toString().toStdString()] = row.toObject()["state"].toObject();
        const char* names[] = {"ME LAA", "TG Mid SAX"};
        for (int i = 0; i < 2; ++i) {
            const curriculum::CustomGoal& g = goals.goals[size_t(i)];
            QCOMPARE(g.patient, std::string("P006"));
            QCOMPARE(g.name, std::string(names[i]) + " P006");
            QCOMPARE(g.view, std::string(i == 0 ? "me_laa" : "tg_mid_sax"));
            QVERIFY(g.hasPose());
            const QJsonObject s = planned.at(names[i]);
            QVERIFY(std::abs(g.pose->advanceMm - s["advance_mm"].toDouble()) < 1e-6);
            QVERIFY(std::abs(g.pose->omniplaneDeg - s["omniplane_deg"].toDouble()) < 1e-6);
            const QImage img(QString::fromStdString(goals.imagePath(g)));
            QCOMPARE(img.width(), 256);
        }
        // An existing file is never overwritten; an unknown view is a usage error.
        const QByteArray before = readAll(file);
        r = run({"goals", "--out", file, "--patients", "1"});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("exists"), qPrintable(r.err));
        QVERIFY(readAll(file) == before);
        r = run({"goals", "--out", dir.filePath("other.json"), "--views", "me_4ch,no_such_view"});
        QCOMPARE(r.code, 2);
        QVERIFY2(r.err.contains("'no_such_view'"), qPrintable(r.err));
        QVERIFY(!QFile::exists(dir.filePath("other.json")));
    }

    void reportWritesATraineesPdf() {
        QTemporaryDir dir;
        const QString db = dir.filePath("progress.sqlite");
        Result r = run({"report", "--out", dir.filePath("x.pdf")});
        QCOMPARE(r.code, 2);
        QVERIFY(r.err.contains("report needs --trainee NAME and --out REPORT.pdf"));
        r = run({"report", "--trainee", "Ada", "--out", dir.filePath("x.pdf"), "--db", dir.filePath("none.sqlite")});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains("none.sqlite: no progress database here"));
        {
            teesim::progress::ProgressDb store(db.toStdString());
            const int64_t session = store.beginSession(store.addTrainee("Ada"), "basic-perioperative", "practice");
            teesim::progress::AttemptRecord a;
            a.sessionId = session;
            a.curriculum = "basic-perioperative";
            a.taskId = a.goalView = "me_4ch";
            a.patient = "P006";
            a.mode = "practice";
            a.started = teesim::utcTimestamp();
            a.timeLimitS = 180;
            a.startState = a.goalState = teesim::probe::ProbeState{100, 0, 0, 0, 0};
            a.trajectory.resize(1);
            a.trajectory[0].state = a.startState;
            store.addAttempt(a);
        }
        r = run({"report", "--list", "--db", db});
        QCOMPARE(r.code, 0);
        QVERIFY2(r.out.contains("Ada\t1 sessions\t1 attempts"), qPrintable(r.out));
        r = run({"report", "--trainee", "Bo", "--out", dir.filePath("bo.pdf"), "--db", db});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains("no trainee 'Bo' (trainees: Ada)"));
        QVERIFY(!QFile::exists(dir.filePath("bo.pdf")));
        r = run({"report", "--trainee", "Ada", "--out", dir.filePath("ada.pdf"), "--db", db});
        QCOMPARE(r.code, 0);
        QVERIFY2(r.out.contains("report of Ada: 1 sessions, 1 attempts, 3 pages"), qPrintable(r.out + r.err));
        QVERIFY(readAll(dir.filePath("ada.pdf")).startsWith("%PDF"));
    }

    void navigateRunsTheAutopilotAndWritesAVideo() {
        QTemporaryDir dir;
        Result r = run({"navigate", "--view", "me_4ch"});
        QCOMPARE(r.code, 2);
        QVERIFY(r.err.contains("navigate needs --view START and --goal GOAL"));
        r = run({"navigate", "--view", "me_4ch", "--goal", "me_9ch", "--exact-hint"});
        QCOMPARE(r.code, 1);
        QVERIFY(r.err.contains("me_9ch"));
        r = run({"navigate", "--view", "me_4ch", "--goal", "me_lax", "--exact-hint", "--model", "x.teemodel"});
        QCOMPARE(r.code, 2);
        r = run({"navigate", "--view", "me_4ch", "--goal", "me_lax", "--exact-hint", "--video", dir.filePath("run.png")});
        QCOMPARE(r.code, 0);
        QVERIFY2(r.out.contains("| P006 | me_4ch | me_lax | exact hint |") && r.out.contains("| yes |"), qPrintable(r.out));
        QVERIFY(r.out.contains("apng -> " + dir.filePath("run.png")));
        QVERIFY(readAll(dir.filePath("run.png")).contains("acTL"));
    }
};

QTEST_APPLESS_MAIN(TestCli)
#include "test_cli.moc"
