#include "anatomy/cohort.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "views/view_planner.h"
#include "common/atomic_file.h"
#include "common/json_util.h"
#include "common/resources.h"
#include "test_util.h"

#include <QTemporaryDir>

#include <QtTest/QtTest>

using namespace teesim;
using namespace teesim::anatomy;

class TestPlanner : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void catalogueHasTheSixViews() {
        const auto& cat = views::ViewCatalogue::defaultCatalogue();
        for (const char* id : {"me_4ch", "me_5ch", "me_2ch", "me_lax", "me_av_sax", "me_laa"}) QCOMPARE(cat.find(id).id, std::string(id));
        QCOMPARE(cat.find("ME 4CH").id, std::string("me_4ch"));
        QVERIFY_THROWS_EXCEPTION(Error, cat.find("me_9ch"));
    }

    void viewsOnSeveralPatients_data() {
        QTest::addColumn<QString>("cohort");
        QTest::addColumn<int>("index");
        for (int i : {0, 1, 2, 3}) QTest::newRow(qPrintable(QString("default-%1").arg(i))) << "default" << i * 97;
        QTest::newRow("laa-0") << "laa" << 0;
    }
    void viewsOnSeveralPatients() {
        QFETCH(QString, cohort);
        QFETCH(int, index);
        auto c = Cohort::byName(cohort.toStdString());
        PatientPtr p = c->patient(c->entries()[size_t(index)].id);
        const views::ViewPlanner planner(*p);
        const auto& tissues = TissueTable::defaultTable();
        // Weighted RMS distance of the view's landmarks to its plane: a wrong plane gives tens
        // of mm. The manoeuvre constraints come first (ME 2CH and LAX keep ME 4CH's depth and
        // rotation), so a plane can miss its landmarks by a few mm. Measured on 29 patients
        // (every 31st): ME 4CH, MC, AV SAX, bicaval, LAA, Asc Ao LAX, Desc Ao SAX and the arch
        // views at most 4.1 mm; ME 2CH 6.7, ME LAX 8.2, the other mid-oesophageal and aortic
        // views at most 9.3; transgastric at most 15.9 (TG 2CH), deep TG 22.2.
        auto maxResidualMm = [](const std::string& id) {
            if (id == "deep_tg_lax") return 25.0;
            return id.rfind("tg_", 0) == 0 ? 18.0 : 10.0;
        };
        for (const auto& v : views::ViewCatalogue::defaultCatalogue().views()) {
            const views::PlannedView pv = planner.plan(v);
            const QString where = QString("%1 %2").arg(QString::fromStdString(p->id()), QString::fromStdString(v.id));
            QVERIFY2(pv.ok(), qPrintable(where + ": " + QString::fromStdString(pv.reason)));
            QVERIFY2(planner.kinematics().limits().contains(pv.state), qPrintable(where + ": outside the limits"));
            QVERIFY2(pv.state.omniplaneDeg >= v.omniplaneMinDeg - 1e-9 && pv.state.omniplaneDeg <= v.omniplaneMaxDeg + 1e-9,
                     qPrintable(where + ": omniplane outside the guideline range"));
            QVERIFY2(pv.residualMm < maxResidualMm(v.id), qPrintable(where + QString(": residual %1 mm").arg(pv.residualMm)));
            if (!v.topStructure.empty())
                QVERIFY2(pv.topStructure == tissues.idOf(v.topStructure),
                         qPrintable(where + ": nearest structure is " + QString::fromStdString(tissues[pv.topStructure].name)));
        }
        // View-specific content.
        const auto four = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_4ch"));
        for (uint8_t l : {labels::kAtriumLeft, labels::kAtriumRight, labels::kVentricleLeft, labels::kVentricleRight,
                          labels::kValveMitral, labels::kValveTricuspid})
            QVERIFY(four.coverage[l] > 0.002);
        const auto two = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_2ch"));
        QVERIFY(two.coverage[labels::kVentricleRight] < 0.01);
        QVERIFY(two.coverage[labels::kVentricleLeft] > 0.05);
        const auto sax = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_av_sax"));
        QVERIFY(sax.normalResidualDeg < 10.0);
        QVERIFY(sax.coverage[labels::kValveAortic] > 0.005);
        const auto lax = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_lax"));
        QVERIFY(lax.coverage[labels::kAorta] > 0.01 && lax.coverage[labels::kValveAortic] > 0.001);
        if (p->hasStructure(labels::kAtrialAppendageLeft)) {
            const auto laa = planner.plan(views::ViewCatalogue::defaultCatalogue().find("me_laa"));
            QVERIFY(laa.coverage[labels::kAtrialAppendageLeft] > 0.005);
        }
    }

    void badCatalogueEntriesAreRefusedNamingTheEntry_data() {
        QTest::addColumn<QString>("edit");
        QTest::addColumn<QString>("expected");
        QTest::newRow("unknown structure") << "must_show=heart_atrium_middle" << "views[2] (me_mitral_commissural): field 'must_show' names an unknown structure 'heart_atrium_middle'";
        QTest::newRow("empty omniplane range") << "omniplane=60,60" << "views[2] (me_mitral_commissural): field 'omniplane_deg' must be a non-empty range";
        QTest::newRow("unknown neighbour") << "from=me_9ch" << "views[2] (me_mitral_commissural): field 'from' names an unknown view 'me_9ch'";
        QTest::newRow("neighbour defined later") << "from=me_lax" << "views[2] (me_mitral_commissural): field 'from' names 'me_lax', which must be defined before this view";
        QTest::newRow("unknown DOF") << "deltas=tilt_deg" << "views[2] (me_mitral_commissural): field 'deltas' names an unknown DOF 'tilt_deg'";
    }
    void badCatalogueEntriesAreRefusedNamingTheEntry() {
        QFETCH(QString, edit);
        QFETCH(QString, expected);
        Json root = loadJsonFile(resourcePath("views.json"));
        Json& v = root["views"][2];
        QCOMPARE(v["id"].get<std::string>(), std::string("me_mitral_commissural"));
        const QStringList kv = edit.split('=');
        if (kv[0] == "must_show") v["must_show"].push_back(kv[1].toStdString());
        if (kv[0] == "omniplane") v["omniplane_deg"] = {kv[1].split(',')[0].toDouble(), kv[1].split(',')[1].toDouble()};
        if (kv[0] == "from") v["from"] = kv[1].toStdString();
        if (kv[0] == "deltas") v["deltas"][kv[1].toStdString()] = {-1, 1};
        QTemporaryDir dir;
        const std::string path = dir.filePath("views.json").toStdString();
        writeFileAtomic(path, root.dump(1));
        const std::string message = testing::errorOf([&] { views::ViewCatalogue::load(path); });
        QVERIFY2(message.find(expected.toStdString()) != std::string::npos, message.c_str());
    }

    void aLabelMapWithoutAStructureMarksItsViewsUnavailable() {
        // A label map with no SVC and no stomach label (and no landmark file): the bicaval and
        // ascending aortic short-axis views are unavailable, naming the SVC, the transgastric
        // views naming the stomach; the others still plan.
        auto c = Cohort::byName("default");
        Phantom ph = c->phantom(c->defaultPatientId());
        for (auto& voxel : ph.volume.voxels)
            if (voxel == labels::kSuperiorVenaCava || voxel == labels::kStomach) voxel = labels::kSoftTissue;
        const PatientPtr p = Patient::fromLabelVolume("no-svc", std::move(ph.volume));
        const views::ViewPlanner planner(*p);
        for (const auto& pv : planner.planAll()) {
            if (pv.viewId == "me_bicaval" || pv.viewId == "me_asc_aortic_sax") {
                QVERIFY2(!pv.available(), pv.viewId.c_str());
                QVERIFY2(pv.reason.find("no superior_vena_cava label") != std::string::npos, pv.reason.c_str());
            } else if (views::ViewCatalogue::defaultCatalogue().find(pv.viewId).group == "transgastric") {
                QVERIFY2(!pv.available(), pv.viewId.c_str());
                QVERIFY2(pv.reason.find("no stomach label") != std::string::npos, pv.reason.c_str());
            } else if (pv.viewId.rfind("me_", 0) == 0 && pv.viewId != "me_asc_aortic_lax") {
                QVERIFY2(pv.available(), (pv.viewId + ": " + pv.reason).c_str());
            }
        }
        QVERIFY(planner.plan("me_4ch").ok());
        QVERIFY(planner.plan("me_2ch").ok());
    }

    void derivedLandmarksSupportTheComprehensiveViews() {
        // Without the construction's landmarks, the ones derived from the labels alone plan
        // the views of every group.
        auto c = Cohort::byName("default");
        Phantom ph = c->phantom(c->defaultPatientId());
        const Landmarks exact = ph.landmarks;
        const PatientPtr p = Patient::fromLabelVolume("derived", std::move(ph.volume));
        const Landmarks& d = p->landmarks();
        for (const char* name : {"ascending_aorta", "descending_aorta", "arch_apex", "svc_junction", "ivc_junction", "ra_centre",
                                 "pulmonic_valve_centre", "lv_centre"}) {
            QVERIFY2(d.has(name), name);
            QVERIFY2((d.byName(name) - exact.byName(name)).norm() < 15.0,
                     qPrintable(QString("%1 derived %2 mm from the construction").arg(name).arg((d.byName(name) - exact.byName(name)).norm())));
        }
        const views::ViewPlanner planner(*p);
        for (const char* id : {"me_4ch", "me_bicaval", "tg_mid_sax", "desc_aortic_sax", "ue_aortic_arch_lax"}) {
            const auto pv = planner.plan(id);
            QVERIFY2(pv.ok(), (std::string(id) + ": " + pv.reason).c_str());
        }
    }
};

QTEST_APPLESS_MAIN(TestPlanner)
#include "test_planner.moc"
