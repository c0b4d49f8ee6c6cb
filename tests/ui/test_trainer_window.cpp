// The trainer window, headless (offscreen platform): it starts on the default patient, keys
// and sliders move the probe and change the image, goals show their image and errors, the
// teaching overlay colours the structures; the 3D view shows the anatomy, the probe, the goal
// probe and the guidance arrows and follows the mouse. Saves a screenshot.

#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "common/json_util.h"
#include "rl/crl_agent.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "curriculum/custom_goals.h"
#include "rl/trainer.h"
#include "ui/anatomy_view.h"
#include "ui/guidance_view.h"
#include "ui/sector_view.h"
#include "ui/trainer_window.h"
#include "common/resources.h"
#include "views/view_planner.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QFile>
#include <QSlider>
#include <QTemporaryDir>
#include <QToolButton>
#include "views/view_catalogue.h"

#include <QtTest/QtTest>
#include <QComboBox>
#include <QLabel>
#include <QStandardItemModel>

using namespace teesim;

namespace {
// Pixel classes of the 3D view (hue in degrees, saturation and value 0-255).
bool isBackground(QColor c) { return std::abs(c.red() - 23) + std::abs(c.green() - 26) + std::abs(c.blue() - 33) < 12; }
bool isReddish(QColor c) { return (c.hsvHue() <= 20 || c.hsvHue() >= 340) && c.hsvSaturation() > 90 && c.value() > 60; }
bool isBluish(QColor c) { return c.hsvHue() >= 200 && c.hsvHue() <= 250 && c.hsvSaturation() > 90 && c.value() > 60; }
bool isGoalGreen(QColor c) { return c.hsvHue() >= 115 && c.hsvHue() <= 150 && c.hsvSaturation() > 150 && c.value() > 80; }
bool isArrowOrange(QColor c) { return c.hsvHue() >= 15 && c.hsvHue() <= 40 && c.hsvSaturation() > 180 && c.value() > 150; }

template <class Pred>
int countPixels(const QImage& image, Pred pred) {
    int n = 0;
    for (int y = 0; y < image.height(); ++y)
        for (int x = 0; x < image.width(); ++x) n += pred(image.pixelColor(x, y)) ? 1 : 0;
    return n;
}

// Pixels that changed from `before` to `after` and now fall in a class.
template <class Pred>
int countChanged(const QImage& before, const QImage& after, Pred pred) {
    if (before.size() != after.size()) return -1;
    int n = 0;
    for (int y = 0; y < after.height(); ++y)
        for (int x = 0; x < after.width(); ++x) {
            const QColor a = before.pixelColor(x, y), b = after.pixelColor(x, y);
            const int d = std::abs(a.red() - b.red()) + std::abs(a.green() - b.green()) + std::abs(a.blue() - b.blue());
            n += d > 30 && pred(b) ? 1 : 0;
        }
    return n;
}

void sendMouse(QWidget* w, QEvent::Type type, QPoint pos, Qt::MouseButton button) {
    QMouseEvent e(type, QPointF(pos), QPointF(w->mapToGlobal(pos)), button,
                  type == QEvent::MouseButtonRelease ? Qt::NoButton : Qt::MouseButtons(button), Qt::NoModifier);
    QApplication::sendEvent(w, &e);
}
} // namespace

class TestTrainerWindow : public QObject {
    Q_OBJECT
private:
    std::unique_ptr<ui::TrainerWindow> m_window;
    std::shared_ptr<const env::PatientBank> m_bank;
    QTemporaryDir m_goalsDir;  // the saved goals of this test ($TEE_GOALS_FILE)
    // A small untrained policy, with a goal-confidence calibration when `confidence` is given.
    QString smallPolicy(const QString& name, std::optional<eval::GoalConfidence> confidence = std::nullopt) {
        rl::AgentConfig c = rl::AgentConfig::fromPreset("crl-ba");
        c.encoderChannels = 8;
        c.featureDim = 32;
        c.hiddenDim = 32;
        c.reprDim = 16;
        const QString path = QDir::currentPath() + "/" + name;
        Json extra = Json::object();
        if (confidence) extra[eval::kGoalConfidenceKey] = confidence->toJson();
        rl::CrlAgent(c, "cpu", 5).saveModel(path.toStdString(), extra);
        return path;
    }

    void waitForNewFrame(int before) { QTRY_VERIFY_WITH_TIMEOUT(m_window->framesShown() > before, testing::kAsyncWaitMs); }
    // Waits until the renders queued by the last change are shown (the last one matches the state).
    void settle() {
        // The frame shown is the state's, then no further frame comes.
        QTRY_VERIFY_WITH_TIMEOUT(m_window->showsCurrentState(), testing::kAsyncWaitMs);
        int seen = -1;
        while (seen != m_window->framesShown()) {
            seen = m_window->framesShown();
            QTest::qWait(150);
        }
        auto* view = m_window->anatomyView();
        QTRY_VERIFY_WITH_TIMEOUT(!view->renderPending(), testing::kAsyncWaitMs);
    }
    // Settles and returns the 3D view's latest image.
    QImage view3d() {
        settle();
        return m_window->anatomyView()->renderedImage();
    }

    // The guidance to a goal with a pose, as the trainer checks it: arrows (or hold still)
    // where the policy's forecast reaches the goal, "unsure" saying how close it comes where not.
    void checkedAgainstThePose() {
        const auto& r = m_window->lastPolicyReading();
        QVERIFY(r.has_value() && r->forecastReachesGoal.has_value());
        if (*r->forecastReachesGoal) {
            QVERIFY(m_window->hasGuidance() || m_window->guidanceHoldStill());
        } else {
            QVERIFY(m_window->guidanceUnsure() && !m_window->hasGuidance());
            QVERIFY2(m_window->guidanceMessage().contains("comes no closer than"), qPrintable(m_window->guidanceMessage()));
        }
    }

private Q_SLOTS:
    void initTestCase() {
        QVERIFY(m_goalsDir.isValid());
        qputenv("TEE_GOALS_FILE", m_goalsDir.filePath("goals.json").toUtf8());
        auto cohort = anatomy::Cohort::byName("default");
        m_bank = std::make_shared<const env::PatientBank>(cohort);
        m_window = std::make_unique<ui::TrainerWindow>(m_bank, cohort->defaultPatientId());
        // The heart stays still for these tests, which wait for the frames to stop
        // (test_trainer_cine, test_real_input and test_monkey run with it beating).
        m_window->setHeartBeats(false);
        m_window->show();
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientReady(), testing::kAsyncWaitMs);
        waitForNewFrame(0);
        QVERIFY(!m_window->liveImage().isNull());
    }

    void anatomyViewShowsTheHeartProbeGoalAndArrows() {
        ui::AnatomyView* view = m_window->anatomyView();
        if (!view->available()) QSKIP("VTK needs an X display: run the test under xvfb-run");
        QTRY_VERIFY_WITH_TIMEOUT(view->anatomyReady(), testing::kAsyncWaitMs);
        const QImage first = view3d();
        QVERIFY(view->renderCount() > 0);
        QCOMPARE(first.size(), view->size());
        // Decimated for a software renderer, and still the whole heart.
        QVERIFY2(view->displayTriangles() > 5000 && view->displayTriangles() < 40000, qPrintable(QString::number(view->displayTriangles())));
        const double pixels = double(first.width()) * first.height();
        const double foreground = countPixels(first, [](QColor c) { return !isBackground(c); }) / pixels;
        const double red = countPixels(first, isReddish) / pixels, blue = countPixels(first, isBluish) / pixels;
        qInfo("3D view %dx%d: %.1f %% drawn, %.2f %% left-heart red, %.2f %% right-heart blue", first.width(),
              first.height(), 100 * foreground, 100 * red, 100 * blue);
        QVERIFY(foreground > 0.12);
        QVERIFY(red > 0.005);
        QVERIFY(blue > 0.003);
        QVERIFY(!view->goalProbeVisible());
        QCOMPARE(countPixels(first, isGoalGreen), 0);

        // Picking a goal draws the goal probe and its sector in the goal colour.
        m_window->selectGoal("me_2ch");
        QVERIFY(view->goalProbeVisible());
        const QImage withGoal = view3d();
        const int green = countChanged(first, withGoal, isGoalGreen);
        qInfo("goal probe and sector: %d green pixels", green);
        QVERIFY2(green > 200, qPrintable(QString::number(green)));

        // Moving the probe redraws the 3D view.
        const int renders = view->renderCount();
        QTest::keyClick(m_window.get(), Qt::Key_W);
        const QImage moved = view3d();
        QVERIFY(view->renderCount() > renders);
        QVERIFY(moved != withGoal);

        // Guidance arrows on the probe.
        QCOMPARE(view->guidanceArrowCount(), 0);
        m_window->setExactHint(true);
        QVERIFY(view->guidanceArrowCount() > 0);
        const QImage arrows = view3d();
        const int orange = countChanged(moved, arrows, isArrowOrange);
        qInfo("guidance arrows: %d orange pixels", orange);
        QVERIFY2(orange > 50, qPrintable(QString::number(orange)));
        m_window->setExactHint(false);
        QCOMPARE(view->guidanceArrowCount(), 0);

        // Mouse: left drag rotates, the wheel zooms, right drag pans; reset restores the view.
        auto* reset = view->findChild<QToolButton*>("reset_camera");
        QVERIFY(reset);
        reset->click();
        const QImage home = view3d();
        const QPoint c = view->rect().center();
        sendMouse(view, QEvent::MouseButtonPress, c, Qt::LeftButton);
        sendMouse(view, QEvent::MouseMove, c + QPoint(80, 30), Qt::LeftButton);
        sendMouse(view, QEvent::MouseButtonRelease, c + QPoint(80, 30), Qt::LeftButton);
        const QImage rotated = view3d();
        QVERIFY(rotated != home);
        QWheelEvent wheel(QPointF(c), QPointF(view->mapToGlobal(c)), QPoint(), QPoint(0, 240), Qt::NoButton, Qt::NoModifier,
                          Qt::NoScrollPhase, false);
        QApplication::sendEvent(view, &wheel);
        const QImage zoomed = view3d();
        QVERIFY(zoomed != rotated);
        QVERIFY(countPixels(zoomed, [](QColor q) { return !isBackground(q); }) >
                countPixels(rotated, [](QColor q) { return !isBackground(q); }));
        sendMouse(view, QEvent::MouseButtonPress, c, Qt::RightButton);
        sendMouse(view, QEvent::MouseMove, c + QPoint(40, 0), Qt::RightButton);
        sendMouse(view, QEvent::MouseButtonRelease, c + QPoint(40, 0), Qt::RightButton);
        QVERIFY(view3d() != zoomed);
        reset->click();
        QCOMPARE(view3d(), home);

        m_window->selectGoal("");
        QVERIFY(!view->goalProbeVisible());
        QTest::keyClick(m_window.get(), Qt::Key_S);
        settle();
    }

    void keysMoveTheProbeAndChangeTheImage() {
        settle();
        const probe::ProbeState before = m_window->state();
        const QImage imageBefore = m_window->liveImage();
        const int frames = m_window->framesShown();
        QTest::keyClick(m_window.get(), Qt::Key_W);
        QCOMPARE(m_window->state().advanceMm, before.advanceMm + probe::ActionScale{}.advanceMm);
        QTest::keyClick(m_window.get(), Qt::Key_E);
        QCOMPARE(m_window->state().omniplaneDeg, before.omniplaneDeg + probe::ActionScale{}.omniplaneDeg);
        waitForNewFrame(frames);
        settle();
        QVERIFY(m_window->liveImage() != imageBefore);
    }

    void slidersMoveTheProbe() {
        settle();
        auto* slider = m_window->findChild<QSlider*>("slider_rotation");
        QVERIFY(slider);
        const int frames = m_window->framesShown();
        slider->setValue(slider->value() + 100);  // +10 deg
        QVERIFY(std::abs(m_window->state().rotationDeg - slider->value() / 10.0) < 1e-9);
        waitForNewFrame(frames);
    }

    void goalPickerGroupsTheLibrary() {
        // Every view, under its group's heading (mid-oesophageal, transgastric, aortic);
        // headings cannot be picked.
        auto* box = m_window->findChild<QComboBox*>("goal");
        QVERIFY(box);
        const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
        QStringList headings;
        int views = 0;
        auto* model = qobject_cast<QStandardItemModel*>(box->model());
        QVERIFY(model);
        for (int i = 1; i < box->count(); ++i) {
            const QString id = box->itemData(i).toString();
            if (id.isEmpty()) {
                headings << box->itemText(i);
                QVERIFY(!(model->item(i)->flags() & Qt::ItemIsEnabled));
            } else {
                ++views;
                const auto& v = catalogue.find(id.toStdString());
                QVERIFY2(headings.last().contains(QString::fromStdString(v.group), Qt::CaseInsensitive), qPrintable(id));
                QVERIFY2(model->item(i)->flags() & Qt::ItemIsEnabled, qPrintable(id + " disabled for the default patient"));
            }
        }
        QCOMPARE(headings.size(), 3);
        QCOMPARE(views, int(catalogue.views().size()));
    }

    void goalsShowTheirImageAndErrors() {
        for (const auto& v : views::ViewCatalogue::defaultCatalogue().views()) {
            const char* view = v.id.c_str();
            m_window->selectGoal(view);
            QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);
            QVERIFY2(m_window->errorText().contains("mm"), qPrintable(m_window->errorText()));
            QVERIFY(m_window->anatomyView()->goalProbeVisible() || !m_window->anatomyView()->available());
        }
        m_window->selectGoal("");
        QVERIFY(m_window->goalImage().isNull());
    }

    void templateGoalsShowAnotherPatientsView() {
        m_window->selectGoal("me_2ch");
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);
        m_window->setTemplatePatient("");
        settle();
        const QImage own = m_window->goalImage();
        const QString ownError = m_window->errorText();
        auto cohort = anatomy::Cohort::byName("default");
        const QString tid = QString::fromStdString(cohort->split(anatomy::Split::Validation).front().id);
        m_window->setTemplatePatient(tid);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->goalImage() != own, testing::kAsyncWaitMs);
        QVERIFY(m_window->anatomyView()->goalProbeVisible() || !m_window->anatomyView()->available());
        // The errors are still measured against this patient's own ME 2CH pose.
        QCOMPARE(m_window->errorText(), ownError);
        m_window->setTemplatePatient("");
        QTRY_VERIFY_WITH_TIMEOUT(m_window->goalImage() == own, testing::kAsyncWaitMs);
    }

    void reachingTheGoalIsAnnounced() {
        m_window->selectGoal("me_2ch");
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);
        settle();
        QVERIFY(!m_window->errorText().contains("reached"));
        // Drive to the goal state exactly.
        auto cohort = anatomy::Cohort::byName("default");
        const views::ViewPlanner planner(*cohort->patient(cohort->defaultPatientId()));
        const int frames = m_window->framesShown();
        m_window->setState(planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_2ch")).state);
        waitForNewFrame(frames);
        settle();
        QVERIFY2(m_window->errorText().contains("reached"), qPrintable(m_window->errorText()));
    }

    void exactHintAutopilotReachesTheGoal() {
        settle();
        m_window->setState(m_window->state());  // refresh
        m_window->selectGoal("me_4ch");
        m_window->setExactHint(true);
        QVERIFY(m_window->hasGuidance());
        settle();
        // The README's screenshot: teaching overlay and exact-hint arrows.
        m_window->setTeachingOverlay(true);
        settle();
        QVERIFY(m_window->grab().save(QDir::currentPath() + "/trainer_window.png"));
        m_window->setTeachingOverlay(false);
        settle();
        const double startError = m_window->positionErrorMm() + m_window->angleErrorDeg();
        QVERIFY(startError > 5.0);
        m_window->setAutopilot(true);
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->autopilotRunning(), testing::kAsyncWaitMs);
        settle();
        QVERIFY(m_window->positionErrorMm() + m_window->angleErrorDeg() < 0.5 * startError);
        QVERIFY2(m_window->errorText().contains("reached"), qPrintable(m_window->errorText()));
        m_window->setExactHint(false);
    }

    void policyGuidanceAppearsAndBadModelsAreRefused() {
        QString why;
        QVERIFY(!m_window->loadPolicy(QDir::currentPath() + "/no_such_model.teemodel", &why));
        QVERIFY(!why.isEmpty());
        QVERIFY(!m_window->hasPolicy());
        // A small, untrained policy: its guidance follows the state, checked against the goal's
        // pose: arrows where its forecast reaches the goal, "unsure" (saying how close it comes)
        // where it does not.
        const QString path = smallPolicy("ui_test_policy.teemodel");
        QVERIFY2(m_window->loadPolicy(path, &why), qPrintable(why));
        QVERIFY(!m_window->policyCalibrated());
        m_window->selectGoal("me_lax");
        const int before = m_window->guidanceUpdates();
        QTest::keyClick(m_window.get(), Qt::Key_Q);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before && !m_window->guidanceBusy(), testing::kAsyncWaitMs);
        checkedAgainstThePose();
        for (double a : m_window->lastPolicyReading()->action) QVERIFY(a >= -1.0 && a <= 1.0);
    }

    void hybridGuidanceTakesTheSearchNearTheGoalAndTheActorElsewhere() {
        // The hybrid follows the calibrated goal score: where it says "closer" or nearer, the
        // critic's single-DOF move; elsewhere the actor's action (the same weights, same state).
        using eval::GuidanceMode;
        auto guidanceIn = [&](GuidanceMode mode) {
            QTRY_VERIFY_WITH_TIMEOUT(!m_window->guidanceBusy(), testing::kAsyncWaitMs);
            const int before = m_window->guidanceUpdates();
            m_window->setGuidanceMode(mode);
            QVERIFY(m_window->guidanceMode() == mode);
            QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before && !m_window->guidanceBusy(), testing::kAsyncWaitMs);
            // The policy's suggestion (the panel may gate it: hold still at the goal).
            QVERIFY(m_window->lastPolicyReading().has_value());
            checkedAgainstThePose();
        };
        auto suggestion = [&] { return m_window->lastPolicyReading()->action; };
        eval::GoalConfidence nearEverywhere, farEverywhere;
        nearEverywhere.closerScore = nearEverywhere.atGoalScore = nearEverywhere.unsureScore = -1e9;
        farEverywhere.closerScore = farEverywhere.atGoalScore = 1e9;
        farEverywhere.unsureScore = -1e9;
        QString why;
        m_window->selectGoal("me_2ch");
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_near.teemodel", nearEverywhere), &why), qPrintable(why));
        guidanceIn(GuidanceMode::Search);
        const probe::DofVector search = suggestion();
        QVERIFY(std::count(search.begin(), search.end(), 0.0) >= std::ptrdiff_t(4));  // one DOF at a time (or holding still)
        guidanceIn(GuidanceMode::Hybrid);
        QVERIFY(suggestion() == search);
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_far.teemodel", farEverywhere), &why), qPrintable(why));
        guidanceIn(GuidanceMode::Actor);
        const probe::DofVector actor = suggestion();
        QVERIFY(actor != search);
        QVERIFY(!m_window->hasGuidance() || m_window->guidance() == actor);  // far from the goal: the arrows are the suggestion
        guidanceIn(GuidanceMode::Hybrid);
        QVERIFY(suggestion() == actor);
        // Without a calibration the hybrid is not offered: the menu greys it out, and asked
        // for it the window guides by the critic search.
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_test_policy.teemodel"), &why), qPrintable(why));
        m_window->setGuidanceMode(GuidanceMode::Hybrid);
        QVERIFY(m_window->guidanceMode() == GuidanceMode::Search);
        auto* modeBox = m_window->findChild<QComboBox*>("guide_mode");
        const auto* items = modeBox ? qobject_cast<QStandardItemModel*>(modeBox->model()) : nullptr;
        QVERIFY(items && !items->item(modeBox->findData(int(GuidanceMode::Hybrid)))->isEnabled());
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->guidanceBusy(), testing::kAsyncWaitMs);
        m_window->selectGoal("");
    }

    void theConfidenceMeterShowsTheBandAndUnsureGuidanceHidesTheArrows() {
        // A policy calibrated so that every score is "closer": the meter lights that band
        // and the arrows are drawn.
        eval::GoalConfidence sure;
        sure.closerScore = sure.unsureScore = -1e9;
        sure.atGoalScore = 1e9;
        QString why;
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_sure.teemodel", sure), &why), qPrintable(why));
        QVERIFY(m_window->policyCalibrated());
        m_window->selectGoal("me_2ch");
        int before = m_window->guidanceUpdates();
        QTest::keyClick(m_window.get(), Qt::Key_E);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before, testing::kAsyncWaitMs);
        QCOMPARE(m_window->goalConfidence(), std::optional(eval::GoalBand::Closer));
        checkedAgainstThePose();
        auto* panel = m_window->findChild<ui::GuidanceView*>();
        QVERIFY(panel);
        // Calibrated so that every score is "at the goal": with a goal that has a pose the
        // errors decide, not the meter (not reached here: the arrows stay).
        eval::GoalConfidence atGoal;
        atGoal.closerScore = atGoal.atGoalScore = atGoal.unsureScore = -1e9;
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_atgoal.teemodel", atGoal), &why), qPrintable(why));
        before = m_window->guidanceUpdates();
        QTest::keyClick(m_window.get(), Qt::Key_E);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before && !m_window->guidanceBusy(), testing::kAsyncWaitMs);
        QCOMPARE(m_window->goalConfidence(), std::optional(eval::GoalBand::AtGoal));
        QVERIFY(!probe::reached(probe::PoseError{m_window->positionErrorMm(), m_window->angleErrorDeg()}));
        QVERIFY(!m_window->guidanceHoldStill());
        checkedAgainstThePose();
        // At the goal pose itself (within the success thresholds): hold still, unless clearly better.
        auto cohort = anatomy::Cohort::byName("default");
        const views::ViewPlanner planner(*cohort->patient(m_window->patientName().toStdString()));
        before = m_window->guidanceUpdates();
        m_window->setState(planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_2ch")).state);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->showsCurrentState() && m_window->guidanceUpdates() > before && !m_window->guidanceBusy(),
                                 testing::kAsyncWaitMs);
        QVERIFY2(m_window->errorText().contains("reached"), qPrintable(m_window->errorText()));
        const env::PolicyReading r = *m_window->lastPolicyReading();
        const bool clearlyBetter = eval::suggestionScore(r) >= r.holdScore + eval::kHoldStillMarginScore;
        QCOMPARE(m_window->guidanceHoldStill(), !clearlyBetter);
        QCOMPARE(m_window->hasGuidance(), clearlyBetter);
        if (!clearlyBetter) QVERIFY2(m_window->guidanceMessage().contains("Hold still"), qPrintable(m_window->guidanceMessage()));
        m_window->setState(planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_4ch")).state);  // away from the goal again
        // Calibrated so that every score is below the calibration's lowest: the panel says the
        // policy is unsure instead of drawing arrows; the meter shows "far".
        eval::GoalConfidence unsure;
        unsure.closerScore = unsure.atGoalScore = unsure.unsureScore = 1e9;
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_unsure.teemodel", unsure), &why), qPrintable(why));
        before = m_window->guidanceUpdates();
        QTest::keyClick(m_window.get(), Qt::Key_Q);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before && !m_window->guidanceBusy(), testing::kAsyncWaitMs);
        // A goal with a pose: the forecast decides, not the old quantile rule.
        checkedAgainstThePose();
        QCOMPARE(m_window->goalConfidence(), std::optional(eval::GoalBand::Far));

        // The exact hint has no meter (it is not the policy).
        m_window->setExactHint(true);
        QVERIFY(m_window->hasGuidance());
        QVERIFY(!m_window->goalConfidence().has_value());
        m_window->setExactHint(false);
        // A malformed calibration refuses the model, naming the field.
        Json bad = sure.toJson();
        bad.erase("at_goal_score");
        const QString badPath = smallPolicy("ui_badcal.teemodel");
        {
            rl::CrlAgent a(rl::AgentConfig::fromJson(rl::ModelInfo::read(badPath.toStdString()).header.at("config"), "c"), "cpu", 0);
            a.load(badPath.toStdString(), true);
            a.saveModel(badPath.toStdString(), Json{{eval::kGoalConfidenceKey, bad}});
        }
        QVERIFY(!m_window->loadPolicy(badPath, &why));
        QVERIFY2(why.contains("at_goal_score"), qPrintable(why));
        m_window->selectGoal("");
        // The guidance the calibration chose for a model is the window's default (the
        // critic search without a choice); a malformed choice refuses the model, naming it.
        eval::GuidanceChoice actorFirst;
        actorFirst.mode = eval::GuidanceMode::Actor;
        actorFirst.actor = {0.8, 6, 2, 10};
        actorFirst.critic = {0.6, 7, 2, 10};
        const QString choicePath = smallPolicy("ui_actor_first.teemodel", sure);
        auto rewrite = [&](const Json& choice) {
            rl::CrlAgent a(rl::AgentConfig::fromJson(rl::ModelInfo::read(choicePath.toStdString()).header.at("config"), "c"), "cpu", 0);
            Json e = a.load(choicePath.toStdString(), true);
            e[eval::kDefaultGuidanceKey] = choice;
            a.saveModel(choicePath.toStdString(), e);
        };
        rewrite(actorFirst.toJson());
        auto* modeBox = m_window->findChild<QComboBox*>("guide_mode");
        QVERIFY(modeBox);
        QVERIFY(m_window->guidanceMode() == eval::GuidanceMode::Search);
        QVERIFY2(m_window->loadPolicy(choicePath, &why), qPrintable(why));
        QVERIFY(m_window->guidanceMode() == eval::GuidanceMode::Actor);
        QCOMPARE(modeBox->currentData().toInt(), int(eval::GuidanceMode::Actor));
        auto* policyLabel = m_window->findChild<QLabel*>("policy_label");
        QVERIFY(policyLabel);
        QVERIFY2(policyLabel->text().contains("default guidance: actor"), qPrintable(policyLabel->text()));
        QVERIFY2(policyLabel->toolTip().contains("default guidance: actor (validation: 80 %"), qPrintable(policyLabel->toolTip()));
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_sure.teemodel", sure), &why), qPrintable(why));
        QVERIFY(m_window->guidanceMode() == eval::GuidanceMode::Search);
        Json badChoice = actorFirst.toJson();
        badChoice["mode"] = "both";
        rewrite(badChoice);
        QVERIFY(!m_window->loadPolicy(choicePath, &why));
        QVERIFY2(why.contains("default_guidance") && why.contains("mode"), qPrintable(why));
    }

    void savedGoalsAndGoalImagesFromFiles() {
        const auto ctx = m_bank->get(m_window->patientName().toStdString());
        // "Save as goal" at a pose between two views: it joins the goal menu.
        auto a = ctx->viewStates.at("me_4ch").toArray();
        a[1] += 20;
        a[2] += 15;
        const probe::ProbeState bookmark = ctx->limits.clamp(probe::ProbeState::fromArray(a));
        m_window->setState(bookmark);
        settle();
        QString why;
        QVERIFY2(m_window->saveCurrentAsGoal("my view", &why), qPrintable(why));
        QVERIFY(m_window->customGoalNames().contains("my view"));
        QVERIFY(!m_window->saveCurrentAsGoal("my view", &why));  // the name is taken
        QVERIFY2(why.contains("exists"), qPrintable(why));
        QVERIFY(!m_window->saveCurrentAsGoal("", &why));
        // Picked from the menu, it is a goal with a pose: its errors show, zero at the bookmark.
        m_window->setState(ctx->viewStates.at("me_2ch"));
        m_window->selectGoal(ui::TrainerWindow::customGoalId("my view"));
        settle();
        QVERIFY(!m_window->goalIsImageOnly());
        QVERIFY(m_window->positionErrorMm() > 1 || m_window->angleErrorDeg() > 5);
        m_window->setState(bookmark);
        settle();
        QVERIFY2(m_window->positionErrorMm() < 0.1 && m_window->angleErrorDeg() < 0.1, qPrintable(m_window->errorText()));
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);

        // Goal images from files: unreadable, blank or too small ones are refused naming the
        // file, and the current goal stays.
        const QString junk = m_goalsDir.filePath("junk.png"), blank = m_goalsDir.filePath("blank.png");
        {
            QFile f(junk);
            QVERIFY(f.open(QIODevice::WriteOnly));
            f.write("not an image");
        }
        QImage white(200, 200, QImage::Format_Grayscale8);
        white.fill(Qt::white);
        QVERIFY(white.save(blank));
        for (const QString& file : {junk, blank, m_goalsDir.filePath("none.png")}) {
            QVERIFY(!m_window->openGoalImage(file, &why));
            QVERIFY2(why.contains(file), qPrintable(why));
            QVERIFY(!m_window->goalIsImageOnly());
        }
        QVERIFY(m_window->customGoalNames() == QStringList{"my view"});
        // A real frame (the live image saved as a screenshot) becomes an image-only goal: no
        // errors, the goal view marked, and the policy still guides towards it.
        const QString shot = m_goalsDir.filePath("screenshot.png");
        QVERIFY(m_window->liveImage().save(shot));
        QVERIFY2(m_window->loadPolicy(smallPolicy("ui_goal_policy.teemodel"), &why), qPrintable(why));
        const int before = m_window->guidanceUpdates();
        QVERIFY2(m_window->openGoalImage(shot, &why), qPrintable(why));
        QVERIFY(m_window->goalIsImageOnly());
        QVERIFY(m_window->customGoalNames().contains("screenshot"));
        QVERIFY2(m_window->errorText().contains("No ground-truth pose"), qPrintable(m_window->errorText()));
        QVERIFY(m_window->goalView()->plain());
        QVERIFY(const_cast<ui::SectorView*>(m_window->goalView())->grab().save(QDir::currentPath() + "/goal-image-only.png"));
        QTest::keyClick(m_window.get(), Qt::Key_W);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before, testing::kAsyncWaitMs);
        QVERIFY(m_window->hasGuidance() || m_window->guidanceUnsure());
        // Both goals are on disk and come back in a new window.
        const curriculum::CustomGoals onDisk = curriculum::loadCustomGoals(m_goalsDir.filePath("goals.json").toStdString());
        QCOMPARE(int(onDisk.goals.size()), 2);
        QVERIFY(onDisk.find("my view")->hasPose() && !onDisk.find("screenshot")->hasPose());
        m_window->selectGoal("");
        QVERIFY(!m_window->goalIsImageOnly());
    }

    void shippedPolicyGuidesAndItsAutopilotLowersTheError() {
        const QString shipped = QString::fromStdString(shippedModelPath());
        if (!QFileInfo::exists(shipped)) QSKIP("no shipped model in models/");
        QVERIFY(m_window->loadShippedPolicy());
        QVERIFY(m_window->hasPolicy());
        // A model trained on another anatomy version: the window keeps using it and says so.
        const Json header = rl::ModelInfo::read(shipped.toStdString()).header;
        if (rl::anatomyVersionOfModel(header.value("extra", Json::object())) != anatomy::kAnatomyVersion)
            QVERIFY2(m_window->policyWarning().contains("anatomy version"), qPrintable(m_window->policyWarning()));
        else
            QVERIFY2(m_window->policyWarning().isEmpty(), qPrintable(m_window->policyWarning()));
        // The guidance the model's calibration chose (the critic search for a model without one).
        const auto choice = eval::recordedGuidance(header.value("extra", Json::object()), shipped.toStdString());
        QVERIFY(m_window->guidanceMode() == (choice ? choice->mode : eval::GuidanceMode::Search));
        // Fixed starts around each standard view of this test patient (never trained on), as
        // in the evaluation: the autopilot's steps (the model's training episode length, as
        // the evaluation gives it) must end closer to the goals than they started, on average.
        const auto ctx = m_bank->get(m_window->patientName().toStdString());
        const std::array<probe::DofVector, 2> offsets = {{{6, -8, 12, 6, 4}, {-6, 10, -12, -8, -5}}};
        double startSum = 0, endSum = 0;
        const Json trained = header.value("extra", Json::object()).value("train_config", Json::object());
        const int episodeSteps = trained.value("env", Json::object()).value("episode_length", 32);
        QVERIFY(episodeSteps >= 1);
        m_window->setAutopilotStepLimit(episodeSteps);
        for (const char* view : {"me_4ch", "me_2ch", "me_lax", "me_av_sax"})
            for (const auto& off : offsets) {
                auto a = ctx->viewStates.at(view).toArray();
                for (int i = 0; i < 5; ++i) a[size_t(i)] += off[size_t(i)];
                const int before = m_window->guidanceUpdates();
                m_window->setState(ctx->limits.clamp(probe::ProbeState::fromArray(a)));
                m_window->selectGoal(view);
                settle();
                QTRY_VERIFY_WITH_TIMEOUT(m_window->guidanceUpdates() > before, testing::kAsyncWaitMs);
                QVERIFY(m_window->hasGuidance());  // the arrows
                startSum += m_window->positionErrorMm() / 5.0 + m_window->angleErrorDeg() / 10.0;
                m_window->setAutopilot(true);
                QTRY_VERIFY_WITH_TIMEOUT(!m_window->autopilotRunning(), testing::kAsyncWaitMs);
                settle();
                endSum += m_window->positionErrorMm() / 5.0 + m_window->angleErrorDeg() / 10.0;
            }
        qInfo("shipped policy autopilot: mean normalised error %.2f -> %.2f", startSum / 8, endSum / 8);
        // A model of the current anatomy must bring the probe closer; one trained on an earlier
        // anatomy (the warning above) guides other patients and is only required to run.
        if (m_window->policyWarning().isEmpty())
            QVERIFY2(endSum < startSum, qPrintable(QString("error %1 -> %2").arg(startSum / 8).arg(endSum / 8)));
        m_window->setAutopilotStepLimit(300);
        m_window->selectGoal("");
    }

    void sessionRecordsAttemptsAndExportRoundTrips() {
        // Earlier tests reached ME 2CH (set directly) and ME 4CH (autopilot).
        const auto& attempts = m_window->attempts();
        QVERIFY(attempts.size() >= 2);
        bool reached2ch = false, autopilot4ch = false;
        for (const auto& a : attempts) {
            reached2ch |= a.goal == "me_2ch" && a.reached;
            autopilot4ch |= a.goal == "me_4ch" && a.reached && a.autopilot && a.moves > 1 && a.pathMm > 0;
            QVERIFY(a.seconds >= 0);
        }
        QVERIFY(reached2ch && autopilot4ch);
        QTemporaryDir dir;
        m_window->exportSession(dir.filePath("s.json"));
        m_window->exportSession(dir.filePath("s.csv"));
        QFile f(dir.filePath("s.json"));
        QVERIFY(f.open(QIODevice::ReadOnly));
        const Json j = Json::parse(f.readAll().toStdString());
        QCOMPARE(j.at("attempts").size(), attempts.size());
        for (size_t i = 0; i < attempts.size(); ++i) {
            QCOMPARE(QString::fromStdString(j["attempts"][i]["goal"].get<std::string>()), attempts[i].goal);
            QCOMPARE(j["attempts"][i]["reached"].get<bool>(), attempts[i].reached);
            QCOMPARE(j["attempts"][i]["moves"].get<int>(), attempts[i].moves);
        }
        QFile csv(dir.filePath("s.csv"));
        QVERIFY(csv.open(QIODevice::ReadOnly));
        QCOMPARE(csv.readAll().count('\n'), qsizetype(attempts.size() + 1));
    }

    void teachingOverlayColoursTheImage() {
        settle();
        QVERIFY(m_window->liveImage().isGrayscale());
        const int frames = m_window->framesShown();
        m_window->setTeachingOverlay(true);
        waitForNewFrame(frames);
        settle();
        QVERIFY(!m_window->liveImage().isGrayscale());
        m_window->setTeachingOverlay(false);
        settle();
    }

    void badPatientsGiveADialogAndTheTrainerKeepsRunning() {
        const QString before = m_window->patientName();
        m_window->openCohortPatient("P99999");
        QVERIFY(m_window->lastError().contains("P99999"));
        QTemporaryDir dir;
        const QString garbage = dir.filePath("garbage.nii");
        QFile f(garbage);
        QVERIFY(f.open(QIODevice::WriteOnly));
        f.write(QByteArray(2000, 'x'));
        f.close();
        m_window->openNifti(garbage);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->lastError().contains(garbage), testing::kAsyncWaitMs);
        QCOMPARE(m_window->patientName(), before);
        const double adv = m_window->state().advanceMm;
        QTest::keyClick(m_window.get(), Qt::Key_S);
        QVERIFY(m_window->state().advanceMm < adv);
    }

    void aLabelMapFromDiskBecomesThePatient() {
        QTemporaryDir dir;
        auto cohort = anatomy::Cohort::byName("default");
        const anatomy::Phantom ph = cohort->phantom(cohort->split(anatomy::Split::Test).at(1).id);
        const QString path = dir.filePath("other.nii.gz");
        anatomy::writeNiftiLabels(path.toStdString(), ph.volume);
        anatomy::writeLandmarkSidecar(path.toStdString(), ph.landmarks);
        const int frames = m_window->framesShown();
        m_window->openNifti(path);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientName() == "other.nii.gz", testing::kAsyncWaitMs);
        waitForNewFrame(frames);
        QVERIFY(!m_window->liveImage().isNull());
        m_window->selectGoal("me_av_sax");
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);
    }

    void aTotalSegmentatorPatientOpensWithItsViewsPlannedAndRendered() {
        // A chest CT's TotalSegmentator output (built from an exported cohort patient: the
        // 'total' and 'heartchambers_highres' folders, nothing else) opens as the patient, and
        // the seed paper's six views are available goals that render.
        QTemporaryDir dir;
        auto cohort = anatomy::Cohort::byName("default");
        const anatomy::Phantom ph = cohort->phantom(cohort->split(anatomy::Split::Test).at(2).id);
        anatomy::TotalSegmentatorExportOptions ex;
        ex.extras = false;
        const std::string root = dir.filePath("seg").toStdString();
        anatomy::exportTotalSegmentator(ph.volume, root, ex);
        anatomy::ImportOptions o;
        o.paths = {root + "/total", root + "/heartchambers_highres"};
        const int frames = m_window->framesShown();
        m_window->openSegmentation(o);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientName() == "total", testing::kAsyncWaitMs);
        QVERIFY2(m_window->importNotes().contains("empty mask"), qPrintable(m_window->importNotes()));
        waitForNewFrame(frames);
        QVERIFY(!m_window->liveImage().isNull());
        auto* box = m_window->findChild<QComboBox*>("goal");
        auto* model = qobject_cast<QStandardItemModel*>(box->model());
        QImage previous;
        for (const char* view : {"me_4ch", "me_5ch", "me_2ch", "me_lax", "me_av_sax", "me_laa"}) {
            const int row = box->findData(QString(view));
            QVERIFY2(row > 0 && (model->item(row)->flags() & Qt::ItemIsEnabled), view);
            m_window->selectGoal(view);
            QTRY_VERIFY2_WITH_TIMEOUT(!m_window->goalImage().isNull() && m_window->goalImage() != previous, view, testing::kAsyncWaitMs);
            previous = m_window->goalImage();
        }

        // A foreign multilabel map (TotalSegmentator's IDs, no class map given) is refused with
        // guidance, and the patient stays.
        anatomy::LabelVolume ml(ph.volume.dims, ph.volume.spacingMm, ph.volume.originMm, 0);
        for (size_t i = 0; i < ml.voxels.size(); ++i)
            if (ph.volume.voxels[i] == anatomy::labels::kEsophagus) ml.voxels[i] = 15;  // 'total': esophagus
            else if (ph.volume.voxels[i] == anatomy::labels::kAorta) ml.voxels[i] = 52;
            else if (ph.volume.voxels[i] >= anatomy::labels::kAtriumLeft && ph.volume.voxels[i] <= anatomy::labels::kHeartWall) ml.voxels[i] = 51;
        anatomy::NiftiWriteOptions foreign;
        foreign.description = "";
        const QString path = dir.filePath("total_ml.nii.gz");
        anatomy::writeNiftiLabels(path.toStdString(), ml, foreign);
        m_window->openNifti(path);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->lastError().contains("do not match this project's label table"), testing::kAsyncWaitMs);
        QVERIFY(m_window->lastError().contains("--labels total"));
        QCOMPARE(m_window->patientName(), QString("total"));
        // Given its class map, it reads as TotalSegmentator's heart-only output: refused,
        // naming the task that gives the chambers.
        anatomy::ImportOptions withMap;
        withMap.paths = {path.toStdString()};
        withMap.labels = "total";
        m_window->openSegmentation(withMap);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->lastError().contains("heartchambers_highres"), testing::kAsyncWaitMs);
        QCOMPARE(m_window->patientName(), QString("total"));
    }

    void theImagesUseTheWindowsSpace() {
        // At 1280x720 and 1920x1080 the live image fills its panel's free area in one
        // dimension (aspect kept, centred in the other), renders near its screen size, and
        // hiding the side panel makes it larger.
        const QSize before = m_window->size();
        for (const QSize size : {QSize(1280, 720), QSize(1920, 1080)}) {
            m_window->resize(size);
            const int frames = m_window->framesShown();
            QTRY_VERIFY2_WITH_TIMEOUT(m_window->size() == size,
                                      qPrintable(QString("window %1x%2, smallest %3x%4").arg(m_window->width()).arg(m_window->height())
                                                     .arg(m_window->minimumSizeHint().width()).arg(m_window->minimumSizeHint().height())),
                                      testing::kAsyncWaitMs);
            waitForNewFrame(frames);
            const ui::SectorView* live = m_window->liveView();
            const QRect r = live->imageRect();
            const QRect area = live->rect().adjusted(8, 24, -48, -8);
            QVERIFY2(r.width() >= area.width() - 2 || r.height() >= area.height() - 2,
                     qPrintable(QString("%1x%2: image %3x%4 in %5x%6").arg(size.width()).arg(size.height()).arg(r.width()).arg(r.height())
                                    .arg(area.width()).arg(area.height())));
            QVERIFY(std::abs((r.top() - area.top()) - (area.bottom() - r.bottom())) <= 2);
            QVERIFY(std::abs((r.left() - area.left()) - (area.right() - r.right())) <= 2);
            // Rendered at about one image pixel per screen pixel (at least the shown width, up to 512).
            QVERIFY2(live->image().width() >= std::min(r.width(), 512) || live->image().width() == 512,
                     qPrintable(QString("rendered %1 px for %2 px").arg(live->image().width()).arg(r.width())));
            const int shownWith = r.width() * r.height();
            m_window->setPanelVisible(false);
            QTRY_VERIFY_WITH_TIMEOUT(live->imageRect().width() * live->imageRect().height() > shownWith, testing::kAsyncWaitMs);
            m_window->setPanelVisible(true);
            QTRY_VERIFY_WITH_TIMEOUT(live->imageRect().width() * live->imageRect().height() == shownWith, testing::kAsyncWaitMs);
        }
        m_window->resize(before);
    }
};

QTEST_MAIN(TestTrainerWindow)
#include "test_trainer_window.moc"
