#!/bin/sh
# A systemd user manager for machines where systemd is not PID 1 (a container), so that
# tests/test_systemd_watchdog.py can run the shipped unit under real systemd.
#   sh hil/user_systemd.sh start   # then: export XDG_RUNTIME_DIR=/run/virgort-systemd
#   sh hil/user_systemd.sh stop
# Run as root. The manager gets its own cgroup (virgort-systemd, v1 name=systemd and the
# v2 hierarchy, as mounted here) and its own mount namespace, in which /run/systemd is a
# private tmpfs holding an empty system/ (so it believes it was booted with systemd);
# the rest of the machine does not see that directory. Its units log to files: there is
# no journald.
set -eu
RUN=/run/virgort-systemd
PIDFILE=$RUN.pid
case "${1:-}" in
start)
    mkdir -p "$RUN" /tmp/virgort-systemd-home && chmod 700 "$RUN"
    for h in /sys/fs/cgroup/systemd /sys/fs/cgroup/unified; do
        [ -d "$h" ] && mkdir -p "$h/virgort-systemd"
    done
    unshare -m --propagation private sh -c '
        for h in /sys/fs/cgroup/systemd /sys/fs/cgroup/unified; do
            [ -d "$h/virgort-systemd" ] && echo $$ > "$h/virgort-systemd/cgroup.procs"
        done
        mount -t tmpfs tmpfs /run/systemd && mkdir -p /run/systemd/system
        HOME=/tmp/virgort-systemd-home XDG_RUNTIME_DIR='"$RUN"' \
            exec /lib/systemd/systemd --user --log-target=console' </dev/null \
        >/tmp/virgort-systemd.log 2>&1 &
    echo $! > "$PIDFILE"
    i=0
    until [ -S "$RUN/systemd/private" ]; do
        i=$((i + 1)); [ $i -gt 50 ] && { echo "no manager; see /tmp/virgort-systemd.log" >&2; exit 1; }
        sleep 0.1
    done
    echo "export XDG_RUNTIME_DIR=$RUN"
    ;;
stop)
    [ -f "$PIDFILE" ] && kill "$(cat "$PIDFILE")" && rm -f "$PIDFILE"
    ;;
*)
    echo "usage: $0 start|stop" >&2; exit 2
    ;;
esac
