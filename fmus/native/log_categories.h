/* The log categories of every native FMU, the one list: X(status, name, description) for each, the
 * category of the messages of that status. fmu.c (a message's category, fmi*SetDebugLogging's
 * check) and the model descriptions (fmus/native/build.py parses this file) use it. */
#ifndef BALLBOT_LOG_CATEGORIES_H
#define BALLBOT_LOG_CATEGORIES_H

#define FMU_LOG_CATEGORIES(X)                                               \
    X(ST_OK, "logEvents", "informational messages (with debug logging on)") \
    X(ST_WARNING, "logStatusWarning", "warnings")                           \
    X(ST_ERROR, "logStatusError", "errors: the call or variable at fault and why")

#endif
