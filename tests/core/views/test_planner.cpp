#include "anatomy/cohort.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "views/view_planner.h"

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
        for (const auto& v : views::ViewCatalogue::defaultCatalogue().views()) {
            const views::PlannedView pv = planner.plan(v);
            const QString where = QString("%1 %2").arg(QString::fromStdString(p->id()), QString::fromStdString(v.id));
            QVERIFY2(planner.kinematics().limits().contains(pv.state), qPrintable(where + ": outside the limits"));
            QVERIFY2(pv.state.omniplaneDeg >= v.omniplaneMinDeg - 1e-9 && pv.state.omniplaneDeg <= v.omniplaneMaxDeg + 1e-9,
                     qPrintable(where + ": omniplane outside the guideline range"));
            QVERIFY2(pv.residualMm < 6.0, qPrintable(where + QString(": residual %1 mm").arg(pv.residualMm)));
            QString missing;
            for (const auto& m : pv.missing) missing += " " + QString::fromStdString(m);
            for (const auto& m : pv.unexpected) missing += " shows " + QString::fromStdString(m);
            QVERIFY2(pv.showsRequired(), qPrintable(where + ": structures:" + missing));
            QVERIFY2(pv.topStructure == labels::kAtriumLeft,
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
};

QTEST_APPLESS_MAIN(TestPlanner)
#include "test_planner.moc"
