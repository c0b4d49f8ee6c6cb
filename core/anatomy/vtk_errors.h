#pragma once
// VTK's error events of one algorithm collected as text (for teesim::Error), not printed.
// For the anatomy module's readers and writers only.

#include <vtkCallbackCommand.h>
#include <vtkCommand.h>
#include <vtkObject.h>
#include <vtkSmartPointer.h>

#include <string>

namespace teesim::anatomy::detail {

struct VtkErrorCatcher {
    std::string message;
    vtkSmartPointer<vtkCallbackCommand> command = vtkSmartPointer<vtkCallbackCommand>::New();
    vtkSmartPointer<vtkCallbackCommand> ignore = vtkSmartPointer<vtkCallbackCommand>::New();
    explicit VtkErrorCatcher(vtkObject* obj) {
        command->SetClientData(this);
        command->SetCallback([](vtkObject*, unsigned long, void* client, void* data) {
            auto* self = static_cast<VtkErrorCatcher*>(client);
            if (self->message.empty() && data) self->message = static_cast<const char*>(data);
        });
        obj->AddObserver(vtkCommand::ErrorEvent, command);
        // Warnings (e.g. "sform flipped compared to qform") are not failures: observed, so
        // VTK does not print them, and dropped.
        obj->AddObserver(vtkCommand::WarningEvent, ignore);
    }
};

// The first line of a VTK message, trailing blanks removed.
inline std::string firstLine(std::string s) {
    const auto nl = s.find('\n');
    if (nl != std::string::npos) s = s.substr(0, nl);
    while (!s.empty() && (s.back() == '\r' || s.back() == ' ')) s.pop_back();
    return s;
}

} // namespace teesim::anatomy::detail
