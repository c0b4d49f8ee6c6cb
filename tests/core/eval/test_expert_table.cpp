// The simulator's expert: on a patient, from every library view to every other it reaches the
// goal, one action step per DOF and move at most, in the taught order (a flexed tip is
// straightened before the probe travels; the flexion is set last); its table counts what it did.

#include "anatomy/cohort.h"
#include "probe/expert.h"
#include "eval/evaluator.h"
#include "eval/expert_table.h"

#include <QtTest/QtTest>

#include <cmath>

using namespace teesim;

class TestExpertTable : public QObject {
    Q_OBJECT
private:
    std::shared_ptr<const env::PatientBank> m_bank;
    env::PatientContextPtr m_ctx;

private Q_SLOTS:
    void initTestCase() {
        m_bank = std::make_shared<env::PatientBank>(anatomy::Cohort::byName("default"));
        m_ctx = m_bank->get("P006");
        QVERIFY(m_ctx->viewStates.count("deep_tg_lax") && m_ctx->viewStates.count("me_4ch"));
    }

    void everyMoveFollowsTheTaughtOrder() {
        const probe::ActionScale step;
        const auto s = step.toArray();
        for (const auto& [fromId, from] : m_ctx->viewStates)
            for (const auto& [toId, to] : m_ctx->viewStates) {
                if (fromId == toId) continue;
                const probe::ExpertPath p = probe::expertPath(*m_ctx->kinematics, m_ctx->limits, from, to, step, 1000);
                QVERIFY2(p.reached, qPrintable(QString::fromStdString(fromId + " -> " + toId)));
                for (size_t k = 1; k < p.states.size(); ++k) {
                    const auto a = p.states[k - 1].toArray(), b = p.states[k].toArray(), g = to.toArray();
                    for (size_t i = 0; i < size_t(probe::kDof); ++i) QVERIFY(std::abs(b[i] - a[i]) <= s[i] + 1e-9);
                    // Travelling along the oesophagus only with a straight tip.
                    if (b[0] != a[0] && std::abs(g[0] - a[0]) > probe::kTravelMm)
                        QVERIFY(std::abs(a[3]) <= probe::kTravelFlexDeg && std::abs(a[4]) <= probe::kTravelFlexDeg);
                    // The flexion moves towards the goal only once the rotation and omniplane are there
                    // (or to straighten the tip for a journey).
                    const bool flexTowardsGoal = (b[3] != a[3] && std::abs(g[3] - b[3]) < std::abs(g[3] - a[3]));
                    if (flexTowardsGoal && std::abs(g[0] - a[0]) <= probe::kTravelMm)
                        QVERIFY(std::abs(g[1] - a[1]) <= s[1] + 1e-9 && std::abs(g[2] - a[2]) <= s[2] + 1e-9);
                }
            }
    }

    void aFlexedTipIsStraightenedBeforeItTravels() {
        // Deep TG LAX (deep, strongly anteflexed) back to ME 4CH: the first moves relax the tip, the depth
        // stays until it is straight.
        const probe::ProbeState tg = m_ctx->viewStates.at("deep_tg_lax"), me = m_ctx->viewStates.at("me_4ch");
        QVERIFY(std::abs(tg.anteflexDeg) > probe::kTravelFlexDeg);
        const auto a = probe::expertAction(tg, me, {});
        QCOMPARE(a[0], 0.0);
        QVERIFY(a[3] * tg.anteflexDeg < 0);
    }

    void theTableCountsEveryPair() {
        const eval::ExpertTable t = eval::runExpertTable(*m_bank, {"P006"}, {"me_4ch", "me_2ch", "tg_mid_sax"}, 1000, 1);
        QCOMPARE(int(t.episodes.size()), 6);
        for (const auto& e : t.episodes) QVERIFY(e.reached && e.moves > 0 && e.pathMm >= e.straightMm - 1e-6);
        const std::string md = t.markdown();
        QVERIFY2(md.find("| all | 6 | 100.0 % |") != std::string::npos, md.c_str());
        QVERIFY(md.find("mid-oesophageal → transgastric") != std::string::npos);
        const std::string csv = t.csv();
        QCOMPARE(std::count(csv.begin(), csv.end(), '\n'), 7L);
        QCOMPARE(int(t.digest.size()), 16);
        // The same episodes, the same digest; others, another.
        QCOMPARE(eval::runExpertTable(*m_bank, {"P006"}, {"me_4ch", "me_2ch", "tg_mid_sax"}, 1000, 2).digest, t.digest);
        QVERIFY(eval::runExpertTable(*m_bank, {"P006"}, {"me_4ch", "me_2ch"}, 1000, 1).digest != t.digest);
    }

    // The expert as an evaluation row: on the protocol's episodes (starts perturbed around the
    // training start views) it reaches every goal, where staying still reaches none.
    void theExpertRowReachesEveryGoal() {
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 2;
        c.goalTypes = {"patient", "5ch"};
        const eval::EvalResult r = eval::evaluate(c, {eval::expertPolicy(c.env.actionScale), eval::stayStillPolicy()});
        int expert = 0, still = 0;
        for (const auto& e : r.episodes) {
            QVERIFY(e.taughtWay.has_value());
            if (e.policy == "expert (exact hint)") {
                ++expert;
                QVERIFY2(e.everReached(), qPrintable(QString::fromStdString(e.view + " from " + e.startView)));
                // The expert ends at the goal's own hand position, never farther than it started.
                QVERIFY(!e.reached || *e.taughtWay);
                QVERIFY(!e.harmed());
            } else {
                still += e.reached;
                QVERIFY(!e.harmed());  // staying still never moves away
            }
        }
        QVERIFY(expert >= 8);
        QVERIFY(still < expert);
        const std::string md = r.markdown();
        QVERIFY(md.find("| reached | harm | reached the taught way |") != std::string::npos);
        QVERIFY2(md.find("| 0.0 % | 100 % |") != std::string::npos, md.c_str());  // the expert's row: no harm, all the taught way
        // The taught way: the omniplane within 15 deg and each flexion within 10 deg of the goal's.
        const probe::ProbeState goal{100, 0, 80, 0, 0};
        QVERIFY(eval::heldTheTaughtWay({104, 9, 94, 9, -9}, goal));
        QVERIFY(!eval::heldTheTaughtWay({100, 0, 54, 0, 0}, goal));
        QVERIFY(!eval::heldTheTaughtWay({100, 0, 80, 0, -17}, goal));
    }
};

QTEST_GUILESS_MAIN(TestExpertTable)
#include "test_expert_table.moc"
