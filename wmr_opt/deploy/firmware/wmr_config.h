/* Compile-time defaults of the firmware. A generated wmr_gains.h (wmr-opt deploy export)
 * may define any of these first; build with -DWMR_HAVE_GAINS_H to include it. */
#ifndef WMR_CONFIG_H
#define WMR_CONFIG_H

#ifdef WMR_HAVE_GAINS_H
#include "wmr_gains.h"
#endif

#define WMR_PROTOCOL_VERSION 1u

#if defined(WMR_GAINS_PROTOCOL_VERSION) && WMR_GAINS_PROTOCOL_VERSION != WMR_PROTOCOL_VERSION
#error "wmr_gains.h was generated for another protocol version"
#endif

#ifndef WMR_WATCHDOG_MS
#define WMR_WATCHDOG_MS 100u            /* no valid TORQUE_CMD this long while armed: trip */
#endif
#ifndef WMR_TORQUE_LIMIT_Q
#define WMR_TORQUE_LIMIT_Q 8192         /* Q5.10: 8 N m per wheel */
#endif
#ifndef WMR_SLEW_LIMIT_Q
#define WMR_SLEW_LIMIT_Q 1024           /* Q5.10 per ms: 1 N m/ms */
#endif
#ifndef WMR_GAIN_HASH
#define WMR_GAIN_HASH 0u
#endif
#ifndef WMR_BUILD_ID
#define WMR_BUILD_ID 0u
#endif

#endif
