// tee-trainer: the desktop TEE navigation trainer.

#include "anatomy/cohort.h"
#include "common/error.h"
#include "ui/trainer_window.h"

#include <QApplication>
#include <QCommandLineParser>
#include <QMessageBox>

#include <iostream>

int main(int argc, char** argv) {
    QApplication app(argc, argv);
    QApplication::setApplicationName("tee-trainer");
    QCommandLineParser parser;
    parser.setApplicationDescription("TEE navigation trainer: steer a simulated TEE probe to the standard views.");
    parser.addHelpOption();
    parser.addOption({"cohort", "Cohort: default or laa.", "name", "default"});
    parser.addOption({"patient", "Patient ID (default: the cohort's first test patient).", "id"});
    parser.addOption({"model", "Guidance policy (a model file from tee-cli train).", "path"});
    parser.process(app);
    try {
        auto cohort = teesim::anatomy::Cohort::byName(parser.value("cohort").toStdString());
        const std::string id = parser.isSet("patient") ? parser.value("patient").toStdString() : cohort->defaultPatientId();
        cohort->entry(id);
        auto bank = std::make_shared<const teesim::env::PatientBank>(cohort);
        teesim::ui::TrainerWindow window(bank, id);
        window.show();
        if (parser.isSet("model")) {
            QString why;
            if (!window.loadPolicy(parser.value("model"), &why))
                QMessageBox::warning(&window, "Guidance model", "Cannot use the guidance model:\n" + why +
                                                                     "\n\nThe trainer works without guidance (manual training).");
        }
        return app.exec();
    } catch (const teesim::Error& e) {
        std::cerr << "tee-trainer: " << e.what() << "\n";
        return 1;
    }
}
