/* Every variable type as a direct feedthrough: each <type>_out is its <type>_in. */
#include <string.h>
#include "model.h"

void model_update_outputs(ModelData *m) {
    V(real_out) = V(real_in);
    V(integer_out) = V(integer_in);
    V(boolean_out) = V(boolean_in);
    strcpy(VSTR(string_out), VSTR(string_in));
#if FMI_MAJOR == 3
    V(float32_out) = V(float32_in);
    V(int8_out) = V(int8_in);
    V(uint8_out) = V(uint8_in);
    V(int16_out) = V(int16_in);
    V(uint16_out) = V(uint16_in);
    V(uint32_out) = V(uint32_in);
    VI64(int64_out) = VI64(int64_in);
    VU64(uint64_out) = VU64(uint64_in);
    memcpy(VBIN(binary_out), VBIN(binary_in), VBIN_LEN(binary_in));
    VBIN_LEN(binary_out) = VBIN_LEN(binary_in);
#endif
}

int model_initialize(ModelData *m) {
    model_update_outputs(m);
    return MODEL_OK;
}

int model_do_step(ModelData *m, double t, double h) {
    (void)t; (void)h;
    model_update_outputs(m);
    return MODEL_OK;
}
