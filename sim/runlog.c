/* runlog.c - the --log writers, CSV and MCAP (see runlog.h). */
#include "runlog.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

/* The CSV's formats: %.9g keeps every figure reproducible bit for bit from the same run. */
const runlog_col_t runlog_cols[RUNLOG_COLS] = {
    { "t", "%.6f", "s", false },
    { "x", "%.9g", "m", false },
    { "y", "%.9g", "m", false },
    { "theta", "%.9g", "rad", false },
    { "v", "%.9g", "m/s", false },
    { "omega", "%.9g", "rad/s", false },
    { "left_speed", "%.9g", "rad/s", false },
    { "right_speed", "%.9g", "rad/s", false },
    { "left_current", "%.9g", "A", false },
    { "right_current", "%.9g", "A", false },
    { "left_voltage", "%.9g", "V", false },
    { "right_voltage", "%.9g", "V", false },
    { "battery_voltage", "%.9g", "V", false },
    { "odom_x", "%.6f", "m", false },
    { "odom_y", "%.6f", "m", false },
    { "odom_theta", "%.6f", "rad", false },
    { "odom_v", "%.6f", "m/s", false },
    { "odom_omega", "%.6f", "rad/s", false },
    { "est_left_speed", "%.3f", "rad/s", false },
    { "est_right_speed", "%.3f", "rad/s", false },
    { "cmd_left_voltage", "%.3f", "V", false },
    { "cmd_right_voltage", "%.3f", "V", false },
    { "state", "%.0f", "", true },
    { "faults", "%.0f", "", true },
    { "warnings", "%.0f", "", true },
    { "tx_dropped", "%.0f", "", true },
};

void runlog_values(double v[RUNLOG_COLS], uint64_t t_us, const plant_state_t *s, const hal_t *h,
                   const fw_status_t *fs)
{
    const double row[RUNLOG_COLS] = {
        (double)t_us * 1e-6, s->x_m, s->y_m, s->theta_rad, s->v_m_s, s->omega_rad_s,
        s->speed_rad_s[0], s->speed_rad_s[1], s->current_a[0], s->current_a[1],
        hal_sim_motor_voltage(h, HAL_SIDE_LEFT), hal_sim_motor_voltage(h, HAL_SIDE_RIGHT),
        plant_battery_voltage_v(h->plant),
        fs->x_um * 1e-6, fs->y_um * 1e-6, fs->theta_urad * 1e-6, fs->v_um_s * 1e-6,
        fs->omega_urad_s * 1e-6, fs->wheel_speed_mrad_s[0] * 1e-3,
        fs->wheel_speed_mrad_s[1] * 1e-3, fs->voltage_mv[0] * 1e-3, fs->voltage_mv[1] * 1e-3,
        fs->state, fs->faults, fs->warnings, fs->tx_dropped,
    };
    memcpy(v, row, sizeof row);
}

void runlog_csv_header(FILE *f)
{
    for (unsigned i = 0; i < RUNLOG_COLS; i++)
        fprintf(f, "%s%c", runlog_cols[i].name, i + 1 < RUNLOG_COLS ? ',' : '\n');
}

void runlog_csv_row(FILE *f, const double v[RUNLOG_COLS])
{
    for (unsigned i = 0; i < RUNLOG_COLS; i++) {
        fprintf(f, runlog_cols[i].fmt, v[i]);
        fputc(i + 1 < RUNLOG_COLS ? ',' : '\n', f);
    }
}

/* ------------------------------------------------------------------ JSON text */

static void jreset(runlog_mcap_t *m)
{
    m->buf[0] = '\0';
    m->len = 0;
}

static void jadd(runlog_mcap_t *m, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void jadd(runlog_mcap_t *m, const char *fmt, ...)
{
    for (;;) {
        const size_t len = m->len;
        va_list ap;
        va_start(ap, fmt);
        int k = vsnprintf(m->buf + len, m->cap - len, fmt, ap);
        va_end(ap);
        if (k < 0)
            return;
        if ((size_t)k < m->cap - len) {
            m->len = len + (size_t)k;
            return;
        }
        char *nb = realloc(m->buf, m->cap * 2);
        if (!nb) {
            m->buf[len] = '\0';
            m->w.failed = true;
            return;
        }
        m->buf = nb;
        m->cap *= 2;
        m->buf[len] = '\0';
    }
}

/* A number as JSON: the shortest decimal that reads back as the same double (null when
 * not finite: JSON has no inf or nan). */
static void jnum(runlog_mcap_t *m, double x)
{
    if (!isfinite(x)) {
        jadd(m, "null");
        return;
    }
    char tmp[40];
    for (int prec = 1; prec <= 17; prec++) {
        snprintf(tmp, sizeof tmp, "%.*g", prec, x);
        if (strtod(tmp, NULL) == x)
            break;
    }
    jadd(m, "%s", tmp);
}

/* foxglove.Time: {"sec":..,"nsec":..} */
static void jtime(runlog_mcap_t *m, uint64_t ns)
{
    jadd(m, "\"timestamp\":{\"sec\":%llu,\"nsec\":%llu}", (unsigned long long)(ns / 1000000000u),
         (unsigned long long)(ns % 1000000000u));
}

static void jsend(runlog_mcap_t *m, uint16_t channel, uint64_t ns)
{
    mcap_message(&m->w, channel, ns, m->buf, m->len);
}

/* ------------------------------------------------------------------ schemas */

/* The Foxglove well-known schemas of the channels written here, as JSON schemas
 * (their fields as https://docs.foxglove.dev/docs/visualization/message-schemas names them). */
#define TIME_SCHEMA                                                                             \
    "\"timestamp\":{\"type\":\"object\",\"title\":\"time\",\"properties\":{"                    \
    "\"sec\":{\"type\":\"integer\",\"minimum\":0},"                                             \
    "\"nsec\":{\"type\":\"integer\",\"minimum\":0,\"maximum\":999999999}},"                     \
    "\"required\":[\"sec\",\"nsec\"]}"
#define XYZ(extra)                                                                              \
    "\"x\":{\"type\":\"number\"},\"y\":{\"type\":\"number\"},\"z\":{\"type\":\"number\"}" extra

#define QUATERNION_SCHEMA                                                                       \
    "{\"title\":\"foxglove.Quaternion\",\"type\":\"object\",\"properties\":{"                 \
    XYZ(",\"w\":{\"type\":\"number\"}") "}}"
#define VECTOR3_SCHEMA                                                                          \
    "{\"title\":\"foxglove.Vector3\",\"type\":\"object\",\"properties\":{" XYZ("") "}}"

static const char frame_transform_schema[] =
    "{\"title\":\"foxglove.FrameTransform\",\"type\":\"object\",\"properties\":{" TIME_SCHEMA ","
    "\"parent_frame_id\":{\"type\":\"string\"},\"child_frame_id\":{\"type\":\"string\"},"
    "\"translation\":" VECTOR3_SCHEMA ",\"rotation\":" QUATERNION_SCHEMA "},"
    "\"required\":[\"timestamp\",\"parent_frame_id\",\"child_frame_id\",\"translation\",\"rotation\"]}";

static const char log_schema[] =
    "{\"title\":\"foxglove.Log\",\"type\":\"object\",\"properties\":{" TIME_SCHEMA ","
    "\"level\":{\"title\":\"foxglove.LogLevel\",\"type\":\"integer\",\"minimum\":0,\"maximum\":5,"
    "\"description\":\"0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL\"},"
    "\"message\":{\"type\":\"string\"},\"name\":{\"type\":\"string\"},"
    "\"file\":{\"type\":\"string\"},\"line\":{\"type\":\"integer\",\"minimum\":0}},"
    "\"required\":[\"timestamp\",\"level\",\"message\",\"name\"]}";

enum { LOG_INFO = 2, LOG_WARNING = 3, LOG_ERROR = 4 };

static uint16_t json_channel(runlog_mcap_t *m, const char *topic, const char *schema_name, const char *schema)
{
    uint16_t s = mcap_schema(&m->w, schema_name, "jsonschema", schema, strlen(schema));
    return mcap_channel(&m->w, s, topic, "json");
}

static void state_schema(runlog_mcap_t *m)
{
    jreset(m);
    jadd(m, "{\"type\":\"object\",\"title\":\"ddrive.SimState\",\"description\":\"ddrive-sim --log: "
            "the plant and the firmware, one row per odometry period (the CSV's columns)\","
            "\"properties\":{");
    for (unsigned i = 0; i < RUNLOG_COLS; i++)
        jadd(m, "%s\"%s\":{\"type\":\"%s\",\"description\":\"%s\"}", i ? "," : "", runlog_cols[i].name,
             runlog_cols[i].integer ? "integer" : "number", runlog_cols[i].unit);
    jadd(m, "},\"required\":[");
    for (unsigned i = 0; i < RUNLOG_COLS; i++)
        jadd(m, "%s\"%s\"", i ? "," : "", runlog_cols[i].name);
    jadd(m, "]}");
}

void runlog_mcap_open(runlog_mcap_t *m, FILE *f, uint8_t node)
{
    memset(m, 0, sizeof *m);
    m->node = node;
    m->cap = 4096;
    m->buf = malloc(m->cap);
    mcap_open(&m->w, f, "", "ddrive-sim", true);
    if (!m->buf) {
        m->w.failed = true;
        return;
    }
    for (unsigned i = 0; i < DDRIVE_JSON_MESSAGE_COUNT; i++)
        m->msg[i] = UINT16_MAX;
    m->raw = json_channel(m, "/ddrive/can", "ddrive.CanFrame", ddrive_json_raw_schema);
    m->tf = json_channel(m, "/tf", "foxglove.FrameTransform", frame_transform_schema);
    m->log = json_channel(m, "/ddrive/log", "foxglove.Log", log_schema);
    state_schema(m);
    m->state = json_channel(m, "/ddrive/sim_state", "ddrive.SimState", m->buf);
}

/* ------------------------------------------------------------------ decoding */

static uint64_t raw_bits(const hal_can_frame_t *fr, const ddrive_json_signal_t *s)
{
    uint64_t all = 0;
    for (unsigned i = 0; i < 8 && i < fr->dlc; i++)
        all |= (uint64_t)fr->data[i] << (8 * i);
    uint64_t v = all >> s->start;
    return s->length < 64 ? v & ((1ull << s->length) - 1u) : v;
}

static int64_t raw_value(const hal_can_frame_t *fr, const ddrive_json_signal_t *s)
{
    uint64_t v = raw_bits(fr, s);
    if (s->is_signed && s->length < 64 && (v >> (s->length - 1u)) & 1u)
        return (int64_t)(v | ~((1ull << s->length) - 1u));
    return (int64_t)v;
}

static const ddrive_json_message_t *lookup(uint16_t id, unsigned *index)
{
    for (unsigned i = 0; i < DDRIVE_JSON_MESSAGE_COUNT; i++) {
        const ddrive_json_message_t *msg = &ddrive_json_messages[i];
        bool hit = (id >> DDRIVE_JSON_NODE_SHIFT) == 0
                       ? msg->broadcast && msg->frame_id == id
                       : !msg->broadcast && (msg->frame_id & 0x1Fu) == (id & 0x1Fu);
        if (hit) {
            *index = i;
            return msg;
        }
    }
    return NULL;
}

/* Whether a (multiplexed) signal is in this frame. */
static bool selected(const ddrive_json_message_t *msg, const ddrive_json_signal_t *s, const hal_can_frame_t *fr)
{
    if (s->mux_ids == NULL)
        return true;
    for (unsigned i = 0; i < msg->signal_count; i++) {
        if (!msg->signals[i].is_multiplexer)
            continue;
        int64_t sel = raw_value(fr, &msg->signals[i]);
        for (unsigned k = 0; k < s->mux_count; k++)
            if (s->mux_ids[k] == sel)
                return true;
    }
    return false;
}

/* A signal's physical value, by name; false if the message has no such signal here. */
static bool value_of(const ddrive_json_message_t *msg, const hal_can_frame_t *fr, const char *name, double *out)
{
    for (unsigned i = 0; i < msg->signal_count; i++) {
        const ddrive_json_signal_t *s = &msg->signals[i];
        if (strcmp(s->name, name) == 0 && selected(msg, s, fr)) {
            *out = (double)raw_value(fr, s) * s->scale + s->offset;
            return true;
        }
    }
    return false;
}

static const char *choice_name(const ddrive_json_message_t *msg, const char *signal, int64_t value)
{
    for (unsigned i = 0; i < msg->signal_count; i++) {
        const ddrive_json_signal_t *s = &msg->signals[i];
        if (strcmp(s->name, signal) != 0)
            continue;
        for (unsigned k = 0; k < s->choice_count; k++)
            if (s->choices[k].value == value)
                return s->choices[k].name;
    }
    return NULL;
}

/* The decoded message as JSON in m->buf, as cantools decodes it (mcap_log.Relay): false
 * when cantools would refuse the frame (too short, no multiplexed signal selected). */
static bool decode_json(runlog_mcap_t *m, const ddrive_json_message_t *msg, const hal_can_frame_t *fr,
                        unsigned node)
{
    if (fr->dlc < msg->length)
        return false;
    jreset(m);
    jadd(m, "{");
    bool muxed = false, any_mux = false;
    for (unsigned i = 0; i < msg->signal_count; i++) {
        const ddrive_json_signal_t *s = &msg->signals[i];
        if (s->mux_ids != NULL)
            muxed = true;
        if (!selected(msg, s, fr))
            continue;
        if (s->mux_ids != NULL)
            any_mux = true;
        int64_t raw = raw_value(fr, s);
        jadd(m, "\"%s\":", s->name);
        if (s->is_int)
            jadd(m, "%lld", (long long)(raw * (int64_t)s->scale + (int64_t)s->offset));
        else
            jnum(m, (double)raw * s->scale + s->offset);
        jadd(m, ",");
    }
    jadd(m, "\"node\":%u}", node);
    return !muxed || any_mux;
}

/* ------------------------------------------------------------------ Foxglove channels */

static void transform(runlog_mcap_t *m, uint64_t ns, const char *parent, const char *child, double x,
                      double y, double theta)
{
    jreset(m);
    jadd(m, "{");
    jtime(m, ns);
    jadd(m, ",\"parent_frame_id\":\"%s\",\"child_frame_id\":\"%s\",\"translation\":{\"x\":", parent, child);
    jnum(m, x);
    jadd(m, ",\"y\":");
    jnum(m, y);
    jadd(m, ",\"z\":0},\"rotation\":{\"x\":0,\"y\":0,\"z\":");
    jnum(m, sin(theta / 2));
    jadd(m, ",\"w\":");
    jnum(m, cos(theta / 2));
    jadd(m, "}}");
    jsend(m, m->tf, ns);
}

static void log_line(runlog_mcap_t *m, uint64_t ns, int level, const char *text)
{
    jreset(m);
    jadd(m, "{");
    jtime(m, ns);
    jadd(m, ",\"level\":%d,\"message\":\"%s\",\"name\":\"node %u\"}", level, text, (unsigned)m->node);
    jsend(m, m->log, ns);
}

/* "A, B" of the bits of value, named by the signal's value table (0x.. when unnamed). */
static void bit_names(const ddrive_json_message_t *msg, const char *signal, unsigned value, char *out, size_t n)
{
    out[0] = '\0';
    for (unsigned bit = 1; bit <= value && bit; bit <<= 1) {
        if (!(value & bit))
            continue;
        const char *name = choice_name(msg, signal, bit);
        size_t len = strlen(out);
        if (name)
            snprintf(out + len, n - len, "%s%s", len ? ", " : "", name);
        else
            snprintf(out + len, n - len, "%s0x%02x", len ? ", " : "", bit);
    }
}

static void on_heartbeat(runlog_mcap_t *m, const ddrive_json_message_t *msg, const hal_can_frame_t *fr,
                         uint64_t ns)
{
    double st, fa, wa;
    if (!value_of(msg, fr, "state", &st) || !value_of(msg, fr, "faults", &fa) ||
        !value_of(msg, fr, "warnings", &wa))
        return;
    const uint8_t state = (uint8_t)st, faults = (uint8_t)fa, warnings = (uint8_t)wa;
    char text[512], names[256], num[2][8];
    if (!m->have_state || state != m->fw_state) {
        const char *now = choice_name(msg, "state", state);
        const char *was = choice_name(msg, "state", m->fw_state);
        snprintf(num[0], sizeof num[0], "%u", state);
        snprintf(num[1], sizeof num[1], "%u", m->fw_state);
        if (m->have_state)
            snprintf(text, sizeof text, "state %s (was %s)", now ? now : num[0], was ? was : num[1]);
        else
            snprintf(text, sizeof text, "state %s", now ? now : num[0]);
        bool bad = now && (strcmp(now, "FAULT") == 0 || strcmp(now, "ESTOP") == 0);
        log_line(m, ns, bad ? LOG_ERROR : LOG_INFO, text);
    }
    unsigned fresh = (unsigned)(faults & ~(m->have_state ? m->faults : 0u));
    if (fresh) {
        bit_names(msg, "faults", fresh, names, sizeof names);
        snprintf(text, sizeof text, "fault %s", names);
        log_line(m, ns, LOG_ERROR, text);
    }
    const unsigned prev = m->have_state ? m->warnings : 0u;
    const struct { unsigned bits; const char *verb; } change[] = {
        { warnings & ~prev & 0xFFu, "on" }, { prev & ~(unsigned)warnings & 0xFFu, "off" } };
    for (unsigned i = 0; i < 2; i++) {
        if (!change[i].bits)
            continue;
        bit_names(msg, "warnings", change[i].bits, names, sizeof names);
        snprintf(text, sizeof text, "warning %s %s", names, change[i].verb);
        log_line(m, ns, LOG_WARNING, text);
    }
    m->have_state = true;
    m->fw_state = state;
    m->faults = faults;
    m->warnings = warnings;
}

static void on_goal_status(runlog_mcap_t *m, const ddrive_json_message_t *msg, const hal_can_frame_t *fr,
                           uint64_t ns)
{
    double goal, status, reason;
    if (!value_of(msg, fr, "goal_id", &goal) || !value_of(msg, fr, "status", &status) ||
        !value_of(msg, fr, "reason", &reason))
        return;
    unsigned g = (unsigned)goal & 0xFFu, st = (unsigned)status & 0xFFu;
    if (g == 0 || m->goal_status[g] == st + 1u)
        return;
    m->goal_status[g] = (uint8_t)(st + 1u);
    const char *sname = choice_name(msg, "status", st);
    const char *rname = choice_name(msg, "reason", (int64_t)reason);
    char text[160];
    if (rname && strcmp(rname, "NONE") != 0)
        snprintf(text, sizeof text, "goal %u %s (%s)", g, sname ? sname : "?", rname);
    else
        snprintf(text, sizeof text, "goal %u %s", g, sname ? sname : "?");
    log_line(m, ns, LOG_INFO, text);
}

void runlog_mcap_frame(runlog_mcap_t *m, uint64_t t_us, const hal_can_frame_t *fr, bool rx)
{
    const uint64_t ns = t_us * 1000u;
    m->frames++;
    jreset(m);
    jadd(m, "{\"id\":%u,\"data\":\"", (unsigned)fr->id);
    for (unsigned i = 0; i < fr->dlc && i < 8u; i++)
        jadd(m, "%02x", fr->data[i]);
    jadd(m, "\",\"direction\":\"%s\"}", rx ? "rx" : "tx");
    jsend(m, m->raw, ns);

    unsigned index = 0;
    const ddrive_json_message_t *msg = lookup(fr->id, &index);
    const unsigned node = (unsigned)fr->id >> DDRIVE_JSON_NODE_SHIFT;
    if (msg == NULL || !decode_json(m, msg, fr, node))
        return;
    if (m->msg[index] == UINT16_MAX) { /* a channel appears with its first frame */
        char topic[64];
        snprintf(topic, sizeof topic, "/ddrive/%s", msg->name);
        char name[64];
        snprintf(name, sizeof name, "ddrive.%s", msg->name);
        uint16_t s = mcap_schema(&m->w, name, "jsonschema", msg->schema, strlen(msg->schema));
        m->msg[index] = mcap_channel(&m->w, s, topic, "json");
    }
    jsend(m, m->msg[index], ns);
    if (node != m->node && node != 0)
        return;
    double x, y, th;
    if (strcmp(msg->name, "ODOM_POSE") == 0 && value_of(msg, fr, "x", &x) && value_of(msg, fr, "y", &y) &&
        value_of(msg, fr, "theta", &th)) {
        transform(m, ns, "odom", "base_link", x, y, th);
    }
    else if (strcmp(msg->name, "HEARTBEAT") == 0)
        on_heartbeat(m, msg, fr, ns);
    else if (strcmp(msg->name, "GOAL_STATUS") == 0)
        on_goal_status(m, msg, fr, ns);
}

void runlog_mcap_row(runlog_mcap_t *m, uint64_t t_us, const double v[RUNLOG_COLS])
{
    const uint64_t ns = t_us * 1000u;
    jreset(m);
    jadd(m, "{");
    char tmp[64];
    for (unsigned i = 0; i < RUNLOG_COLS; i++) {
        /* the CSV's own text of the value: the two read back the same */
        if (isfinite(v[i]))
            snprintf(tmp, sizeof tmp, runlog_cols[i].fmt, v[i]);
        else
            snprintf(tmp, sizeof tmp, "null");
        jadd(m, "%s\"%s\":%s", i ? "," : "", runlog_cols[i].name, tmp);
    }
    jadd(m, "}");
    jsend(m, m->state, ns);
    /* odometry starts where the plant does: odom is world (mcap_log.Relay) */
    if (!m->odom_sent || ns - m->odom_sent_ns >= DDRIVE_JSON_SCENE_PERIOD_NS) {
        m->odom_sent = true;
        m->odom_sent_ns = ns;
        transform(m, ns, "world", "odom", 0.0, 0.0, 0.0);
    }
    transform(m, ns, "world", "truth", v[1], v[2], v[3]);
}

bool runlog_mcap_close(runlog_mcap_t *m)
{
    bool ok = mcap_close(&m->w);
    free(m->buf);
    m->buf = NULL;
    return ok;
}
