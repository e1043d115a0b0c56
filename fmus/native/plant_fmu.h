/* The native ForkliftPlant's law state: plant_model.h's library (the twin of plant/model.py). */
#ifndef PLANT_FMU_H
#define PLANT_FMU_H

#include "plant_model.h"

typedef struct {
    plant_params params; /* from the FMU's parameters at initialization (PlantParams' defaults for the rest) */
    plant_state plant;   /* plain data: the FMU state copies it with the framework's FmuState */
} ModelState;

#endif
