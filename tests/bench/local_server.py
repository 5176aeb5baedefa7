"""A local envgrid server for the farm benchmarks: started on a free loopback port, returned once it answers."""
import os, socket, subprocess, time, urllib.request


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def start_server(bin_dir, state_dir, extra=(), log=None):
    """Starts `envgrid-server serve` (stdout and stderr to the file `log`, or discarded) and waits up to
    10 s for /healthz. Returns (process, url, port)."""
    port = free_port()
    url = "http://127.0.0.1:%d" % port
    out = open(log, "w") if log else subprocess.DEVNULL
    server = subprocess.Popen([os.path.join(bin_dir, "envgrid-server"), "serve", "--listen", "127.0.0.1:%d" % port,
                               "--state-dir", state_dir, *extra], stdout=out,
                              stderr=subprocess.STDOUT if log else subprocess.DEVNULL)
    for _ in range(200):
        try:
            urllib.request.urlopen(url + "/healthz", timeout=1)
            break
        except Exception:
            time.sleep(0.05)
    return server, url, port
