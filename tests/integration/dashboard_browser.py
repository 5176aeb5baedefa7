#!/usr/bin/env python3
"""The dashboard in a real browser (Debian's chromium + chromium-driver, Selenium from PyPI): a page
without a token shows only the login form, a wrong token is refused, the right one shows the farm;
a job paused from the page gets no tile while a worker waits, resumes from the page, its preview
changes as tiles arrive, it completes; a worker drained from the page exits 0; with the event stream
blocked the page falls back to polling and still follows the farm. Screenshots of each
step go to SHOTS (CI keeps build/ as artifacts).

usage: dashboard_browser.py BIN URL ADMIN_TOKEN WORKER_TOKEN_FILE SCENE ENV WORK SHOTS
"""
import json, os, subprocess, sys, time, urllib.request

from selenium import webdriver
from selenium.common.exceptions import NoSuchElementException, StaleElementReferenceException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import Select


def main():
    bin_dir, url, token, worker_token_file, scene, env, work, shots = sys.argv[1:9]
    os.makedirs(shots, exist_ok=True)

    def api(method, path, body=None):
        req = urllib.request.Request(url + path, data=None if body is None else json.dumps(body).encode(), method=method)
        req.add_header("Authorization", "Bearer " + token)
        with urllib.request.urlopen(req, timeout=30) as r:
            return json.loads(r.read())

    def submit(*extra):
        size = list(extra) or ["--width", "320", "--height", "240", "--spp", "64", "--bucket", "32"]
        out = subprocess.run([os.path.join(bin_dir, "envgrid-server"), "submit", "--server", url, "--token-file",
                              os.path.join(work, "admin.token"), scene, "--env", env, "-o", os.path.join(work, "b.exr"),
                              *size, "--learn-paths", "20000", "--no-wait", "-q"], capture_output=True, text=True,
                             timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
        return api("GET", "/v1/jobs")["jobs"][-1]["id"]

    # A job big enough to watch (about 20 s on one thread), submitted before any worker runs.
    job_id = submit()

    options = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1000"):
        options.add_argument(a)
    options.binary_location = "/usr/bin/chromium"
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    worker = None
    step = [0]

    def shot(name):
        step[0] += 1
        driver.save_screenshot(os.path.join(shots, "%02d-%s.png" % (step[0], name)))

    def wait_for(what, condition, timeout=60):
        end = time.time() + timeout
        while time.time() < end:
            try:
                if condition():
                    return
            except (NoSuchElementException, StaleElementReferenceException):
                pass
            time.sleep(0.2)
        shot("timeout")
        raise AssertionError("timed out waiting for " + what)

    def row():
        return driver.find_element(By.ID, "job-" + job_id)

    try:
        driver.get(url + "/")
        shot("login")
        assert driver.find_element(By.ID, "login").is_displayed()
        assert not driver.find_element(By.ID, "app").is_displayed()
        assert job_id not in driver.page_source, "a page without a token must not show jobs"
        driver.find_element(By.ID, "token").send_keys("not-the-token")
        driver.find_element(By.ID, "login-button").click()
        wait_for("the refusal", lambda: "not the admin token" in driver.find_element(By.ID, "login-error").text)
        shot("wrong-token")
        driver.find_element(By.ID, "token").clear()
        driver.find_element(By.ID, "token").send_keys(token)
        driver.find_element(By.ID, "login-button").click()
        wait_for("the job list", lambda: row().is_displayed())
        wait_for("live updates", lambda: driver.find_element(By.ID, "connection").text == "live")
        assert token not in driver.current_url
        shot("jobs")

        row().find_element(By.CLASS_NAME, "act-pause").click()
        wait_for("the job paused", lambda: row().get_attribute("data-paused") == "yes")
        shot("paused")
        worker_log = open(os.path.join(work, "worker-browser.log"), "w")
        worker = subprocess.Popen([os.path.join(bin_dir, "envgrid-worker"), "work", "--server", url, "--token-file",
                                   worker_token_file, "--cache-dir", os.path.join(work, "cache-browser"), "--name",
                                   "browser-worker", "--threads", "1"], stdout=worker_log, stderr=subprocess.STDOUT)
        # The worker registers (however long a loaded machine takes), then asks for work: a paused job
        # hands out nothing. A fixed sleep here failed the test once under a full parallel ctest.
        wait_for("the worker registered", lambda: len(api("GET", "/v1/workers")["workers"]) == 1)
        time.sleep(2)
        job = api("GET", "/v1/jobs/" + job_id)
        assert job["tiles_done"] == 0 and job["learn_parts_done"] == 0, job

        # On the job's own page: resume there and watch the frame come in.
        row().find_element(By.CLASS_NAME, "open").click()
        actions = lambda: driver.find_element(By.ID, "job-actions")
        wait_for("the job page", lambda: actions().get_attribute("data-paused") == "yes")
        actions().find_element(By.CLASS_NAME, "act-resume").click()
        wait_for("the job resumed", lambda: actions().get_attribute("data-paused") == "no")
        previews = set()

        def preview_grows():
            img = driver.find_element(By.ID, "preview")
            tiles = img.get_attribute("data-tiles")
            if tiles and img.get_attribute("src"):
                if tiles not in previews:
                    previews.add(tiles)
                    shot("preview-%s-tiles" % tiles)
            return len(previews) >= 3
        wait_for("the preview to change as tiles arrive", preview_grows, timeout=120)
        tiles = driver.find_elements(By.CSS_SELECTOR, "#tile-map .tile")
        assert len(tiles) == 80, len(tiles)  # 320 x 240 in 32-pixel buckets
        tiles[0].click()
        wait_for("the tile's details", lambda: "worker" in driver.find_element(By.ID, "tile-info").text)
        driver.find_element(By.ID, "back").click()
        wait_for("the job completed", lambda: row().get_attribute("data-state") == "completed", timeout=180)
        shot("completed")

        driver.find_element(By.ID, "tab-workers").click()
        wid = api("GET", "/v1/workers")["workers"][0]["id"]
        wait_for("the worker row", lambda: driver.find_element(By.ID, "worker-" + wid).is_displayed())
        driver.find_element(By.ID, "worker-" + wid).find_element(By.CLASS_NAME, "act-drain").click()
        wait_for("the worker draining", lambda: driver.find_element(By.ID, "worker-" + wid).get_attribute("data-draining") == "yes")
        shot("draining")
        assert worker.wait(timeout=60) == 0, "a drained worker exits 0"
        worker = None

        # The stream sends only what changed: the gone worker's age still ticks on the page, and a job
        # submitted, then canceled and deleted through the API, comes into the list and leaves it.
        seen = lambda: int(driver.find_element(By.ID, "worker-" + wid).find_element(By.CLASS_NAME, "seen").text.split()[0])
        first_seen = seen()
        wait_for("the worker's age to tick", lambda: seen() >= first_seen + 2, timeout=20)
        driver.find_element(By.ID, "tab-jobs").click()
        other = submit()
        wait_for("the new job in the list", lambda: driver.find_element(By.ID, "job-" + other).is_displayed())
        api("POST", "/v1/jobs/%s/cancel" % other)
        wait_for("the job canceled", lambda: driver.find_element(By.ID, "job-" + other).get_attribute("data-state") == "canceled")
        api("DELETE", "/v1/jobs/" + other)
        wait_for("the deleted job to leave the live list", lambda: not driver.find_elements(By.ID, "job-" + other))
        assert driver.find_element(By.ID, "connection").text == "live"

        # Bulk actions on a selection, each saying how many of the selected jobs it applied to: two queued
        # jobs and the completed one ticked, paused (only the two can be), canceled, then the two deleted.
        pair = [submit(), submit()]
        message = lambda: driver.find_element(By.ID, "message").text
        tick = lambda j: driver.find_element(By.ID, "job-" + j).find_element(By.CLASS_NAME, "select").click()
        for j in pair + [job_id]:
            wait_for("job %s in the list" % j, lambda: driver.find_element(By.ID, "job-" + j).is_displayed())
            tick(j)
        wait_for("3 selected", lambda: driver.find_element(By.ID, "bulk-count").text == "3 selected")
        driver.find_element(By.CSS_SELECTOR, "#bulk .bulk-pause").click()
        wait_for("the bulk pause's count", lambda: message().startswith("Paused 2 of 3 selected jobs; not applied: " + job_id))
        assert all(api("GET", "/v1/jobs/" + j)["paused"] for j in pair)
        tick(job_id)
        driver.find_element(By.CSS_SELECTOR, "#bulk .bulk-cancel").click()
        wait_for("the bulk cancel's count", lambda: message() == "Canceled 2 of 2 selected jobs")
        wait_for("both canceled", lambda: all(driver.find_element(By.ID, "job-" + j).get_attribute("data-state") == "canceled" for j in pair))
        shot("bulk-canceled")
        driver.find_element(By.CSS_SELECTOR, "#bulk .bulk-delete").click()
        driver.switch_to.alert.accept()
        wait_for("the bulk delete's count", lambda: message() == "Deleted 2 of 2 selected jobs")
        wait_for("both gone", lambda: not any(driver.find_elements(By.ID, "job-" + j) for j in pair))
        assert driver.find_element(By.ID, "bulk-count").text == "0 selected"

        # A range job's page: a frame picker listing its frames, following the one rendering; a frame picked
        # shows that frame's preview.
        worker = subprocess.Popen([os.path.join(bin_dir, "envgrid-worker"), "work", "--server", url, "--token-file",
                                   worker_token_file, "--cache-dir", os.path.join(work, "cache-browser"), "--name",
                                   "range-worker", "--threads", "1"], stdout=worker_log, stderr=subprocess.STDOUT)
        shot_range = submit("--width", "96", "--height", "64", "--spp", "4", "--bucket", "32", "--frames", "1-3")
        wait_for("the range job in the list", lambda: driver.find_element(By.ID, "job-" + shot_range).is_displayed())
        driver.find_element(By.ID, "refresh").click()
        wait_for("the refresh's count", lambda: message().startswith("Refreshed: "))
        wait_for("the range's frame count", lambda: "frames " in driver.find_element(By.ID, "job-" + shot_range)
                 .find_element(By.CLASS_NAME, "tiles").text)
        driver.find_element(By.ID, "job-" + shot_range).find_element(By.CLASS_NAME, "open").click()
        picker = lambda: driver.find_element(By.ID, "frame-select")
        wait_for("the frame picker", lambda: driver.find_element(By.ID, "frame-pick").is_displayed())
        wait_for("three frames listed", lambda: len(picker().find_elements(By.TAG_NAME, "option")) == 3)
        wait_for("the range completed", lambda: api("GET", "/v1/jobs/" + shot_range)["state"] == "completed", timeout=120)
        wait_for("the last frame followed", lambda: driver.find_element(By.ID, "preview").get_attribute("data-frame") == "3")
        Select(picker()).select_by_value("1")
        wait_for("frame 1's preview", lambda: driver.find_element(By.ID, "preview").get_attribute("data-frame") == "1")
        wait_for("its tiles", lambda: "frame 1: preview after 6 of 6 tiles" in driver.find_element(By.ID, "preview-caption").text)
        shot("range-frame-1")
        worker.terminate()
        worker.wait(timeout=60)
        worker = None
        driver.find_element(By.ID, "back").click()

        # Without the event stream (blocked in the browser) the page polls, and still follows the farm:
        # a job deleted through the API leaves the list. The token survives the reload (no new login).
        driver.execute_cdp_cmd("Network.enable", {})
        driver.execute_cdp_cmd("Network.setBlockedURLs", {"urls": ["*/v1/events*"]})
        driver.refresh()
        wait_for("the polling fallback", lambda: driver.find_element(By.ID, "connection").text == "polling", timeout=30)
        wait_for("the job list by polling", lambda: row().is_displayed())
        api("DELETE", "/v1/jobs/" + job_id)
        wait_for("the deleted job to leave the list", lambda: not driver.find_elements(By.ID, "job-" + job_id))
        shot("polling")
        print("dashboard: login, pause, resume, %d previews, completed, drain, bulk actions, polling: all seen"
              % len(previews))
    finally:
        if worker is not None:
            worker.kill()
        driver.quit()


if __name__ == "__main__":
    main()
