/* The native ForkliftPlant FMU: plant_model.c (the twin of plant/model.py's ForkliftPlantModel) in
 * fmus/plant.py's FMU. model_variables.h's generated plant_*_values functions map the FMU's values,
 * declared once in the Python table, to the library's arrays and plant_params. */
#include <stdio.h>

#include "fmu_framework.h"

/* plant_model.c's messages are the Python ValueError's text: the base words them "step failed: ValueError" */
static void value_error(LawError *error, const char *message) {
    snprintf(error->text, sizeof error->text, "%s", message);
    error->value_error = 1;
}

/* ForkliftPlant.initialize and initial_outputs: the model from the parameters, then a step of 0 s to take
 * in the inputs' start values (payload), so that the outputs are defined before the first step. */
int model_initialize(Instance *instance) {
    ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    char message[PLANT_MESSAGE_SIZE];
    double inputs[PLANT_N_INPUTS], outputs[PLANT_N_OUTPUTS];
    plant_params_from_values(&m->params, v);
    if (plant_reset(&m->plant, &m->params, message, sizeof message) != PLANT_OK)
        return fmu_fail(instance, "%s", message);
    plant_inputs_from_values(inputs, v);
    if (plant_step(&m->plant, &m->params, 0.0, inputs, message, sizeof message) != PLANT_OK)
        return fmu_fail(instance, "initialization failed: ValueError: %s", message);
    plant_outputs(&m->plant, &m->params, outputs);
    plant_outputs_to_values(v, outputs);
    return 0;
}

int model_parameters_changed(Instance *instance, fmi2Real t) {
    (void)instance, (void)t; /* no tunable parameters */
    return 0;
}

/* ForkliftPlant.step: the model advances exactly h with the inputs held; its outputs */
int model_step(Instance *instance, fmi2Real t, fmi2Real h) {
    ModelValues *v = &instance->state.values;
    ModelState *m = &instance->state.model;
    char message[PLANT_MESSAGE_SIZE];
    double inputs[PLANT_N_INPUTS], outputs[PLANT_N_OUTPUTS];
    plant_inputs_from_values(inputs, v);
    if (plant_step(&m->plant, &m->params, h, inputs, message, sizeof message) != PLANT_OK) {
        LawError error;
        value_error(&error, message);
        return fmu_fail_step(instance, t, &error);
    }
    plant_outputs(&m->plant, &m->params, outputs);
    plant_outputs_to_values(v, outputs);
    return 0;
}
