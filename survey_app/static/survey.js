// The trial page: play the clip, unlock the answers after it ended once, save the answer.
// A POST is retried through network failures and 503 (server busy) for up to two minutes and
// through a few other 5xx; a 4xx is final. The page moves on only after a 200, and says plainly
// when an answer was not stored (another tab answered first, the server gave up).
// The server decides whether the clip was watched (it counts the bytes it sent and times play to
// ended on its own clock); the page only reports. A playback rate other than 1 is undone and
// reported. A clip that fails to play or stays stuck buffering leads, after the study's limits,
// to the technical-problem page if the server agrees it delivered the clip and saw the attempt;
// otherwise, and at any other limit, the page offers "Try again", which watches the trial afresh.
// Once this clip's end is accepted the next trial's clip is fetched into the browser's cache.
// The screen check keeps running: a window that becomes smaller than the study needs pauses the
// video and locks the answers until it is large enough again.
"use strict";
(function () {
  const root = document.getElementById("trial");
  const video = document.getElementById("clip");
  const playButton = document.getElementById("play");
  const form = document.getElementById("answer");
  const status = document.getElementById("status");
  const warning = document.getElementById("warning");
  const continueLink = document.getElementById("continue");
  const csrf = document.querySelector('meta[name="csrf-token"]').content;
  const clipId = root.dataset.clipId;
  const buffering = document.getElementById("buffering");
  const nextClip = document.getElementById("next-clip");
  const retryButton = document.getElementById("retry");
  const maxFailures = Number(root.dataset.maxFailures);
  const maxStallMs = Number(root.dataset.maxStallS) * 1000;
  let furthest = 0;  // seconds watched so far; seeking beyond it is undone
  let failures = 0;  // playback errors so far
  let stuckSince = null;  // when playback last stopped making progress while it should play
  let stallSent = false;  // this stall was reported as an event
  let stallAckedAt = null;  // when the server acknowledged this stall: its clock starts no later
  let reported = false;
  let unlocked = false;
  let confirmSame = false;
  let events = Promise.resolve();
  const smallNotice = document.getElementById("too-small");
  const firstQuestion = form.querySelector("fieldset");
  const needWidth = Number(root.dataset.needW);
  const needHeight = Number(root.dataset.needH);
  let tooSmall = false;

  const MAX_SERVER_ERRORS = 4;  // 5xx other than 503 in a row before giving up
  const MAX_RETRY_MS = 120000;  // network failures and 503 are retried this long
  const GAVE_UP = "Your answer could not be saved just now. Please check your connection and press Next again, " +
    "or reload the page in a minute; your earlier answers are saved.";

  const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
  const STALL_REPORT_MS = 1000;  // stuck this long without a waiting event: reported as a stall

  async function post(url, body) {
    const started = Date.now();
    let serverErrors = 0;
    for (let attempt = 0; ; attempt++) {
      let response = null;
      try {
        response = await fetch(url, {
          method: "POST",
          headers: {"Content-Type": "application/json", "X-CSRFToken": csrf},
          body: JSON.stringify(body),
          credentials: "same-origin",
        });
      } catch (err) {
        response = null;  // network failure: retried below
      }
      if (response !== null && response.status < 500) {
        let data;
        try {
          data = await response.json();
        } catch (err) {
          data = {error: "The server's answer was not understood; please reload the page.", kind: "error"};
        }
        return {status: response.status, data: data};
      }
      if (response !== null && response.status !== 503) serverErrors += 1;
      if (serverErrors >= MAX_SERVER_ERRORS || Date.now() - started > MAX_RETRY_MS) {
        return {status: response === null ? 0 : response.status, data: {error: GAVE_UP, kind: "gave-up"}};
      }
      status.textContent = response !== null && response.status === 503 ? "the server is busy; retrying…" : "saving… (retrying)";
      await sleep(Math.min(500 * 2 ** attempt, 5000));
    }
  }

  function showProblem(result) {
    status.textContent = "";
    warning.textContent = result.data.error;
    warning.hidden = false;
    if (result.status === 409 || result.status === 403) {
      continueLink.href = result.data.next || "/";
      continueLink.hidden = false;
    }
  }

  function offerRetry(message) {
    status.textContent = "";
    warning.textContent = message;
    warning.hidden = false;
    retryButton.hidden = false;
    retryButton.disabled = false;
  }

  retryButton.addEventListener("click", async () => {
    retryButton.disabled = true;
    const result = await post(root.dataset.retryUrl, {clip_id: clipId});
    if (result.status !== 200) {
      showProblem(result);
      retryButton.disabled = false;
      return;
    }
    try {  // fetch the clip anew, past the browser's cache, so the server sends (and counts) it again
      const response = await fetch(window.playableSource(video).src, {credentials: "same-origin", cache: "reload"});
      await response.arrayBuffer();
    } catch (err) {
      // the reloaded page's player tries again
    }
    window.location.reload();
  });

  function sendEvent(kind) {
    const body = {clip_id: clipId, kind: kind, media_time_s: video.currentTime};
    events = events.then(() => post(root.dataset.eventUrl, body)).then((result) => {
      if (result.status === 429) offerRetry(result.data.error);  // the trial's event limit: watch it afresh
      return result;
    });
    return events;
  }

  function setEnabled(enabled) {
    form.querySelectorAll("input, textarea, button").forEach((el) => { el.disabled = !enabled; });
  }

  async function reportProblem(reason) {
    if (reported) return;
    reported = true;
    const result = await post(root.dataset.problemUrl, {clip_id: clipId, reason: reason});
    if (result.status === 200) {
      window.location.assign(result.data.next);
      return;
    }
    if (result.status === 409 && result.data.kind === "unearned" && result.data.wait_s > 0) {
      await sleep(result.data.wait_s * 1000);  // the server's clock has not yet seen the whole stall
      reported = false;
      reportProblem(reason);
      return;
    }
    if (result.status === 409 && result.data.retry) {
      offerRetry(result.data.error);
      return;
    }
    reported = false;
    showProblem(result);
  }

  function stuck(kind) {
    buffering.hidden = false;
    if (stuckSince === null) stuckSince = Date.now();
    if (!stallSent) {
      stallSent = true;
      sendEvent(kind).then((result) => {
        if (result.status === 200 && stuckSince !== null && stallAckedAt === null) stallAckedAt = Date.now();
      });
    }
  }

  function progressing() {
    buffering.hidden = true;
    stuckSince = null;
    stallSent = false;
    stallAckedAt = null;
  }

  function failed() {
    failures += 1;
    buffering.hidden = false;
    buffering.textContent = "The video could not be played; trying again…";
    sendEvent("error").then(() => {
      if (failures >= maxFailures) {
        reportProblem("error");
      } else {
        setTimeout(() => { video.load(); playButton.disabled = false; }, 1000 * failures);
      }
    });
  }

  function checkWindow() {
    const small = window.innerWidth < needWidth || window.innerHeight < needHeight;
    if (small === tooSmall) return;
    tooSmall = small;
    smallNotice.hidden = !small;
    if (small) {
      video.pause();
      setEnabled(false);
    } else if (unlocked) {
      setEnabled(true);
    }
    playButton.disabled = small || !video.paused;
  }
  window.addEventListener("resize", checkWindow);

  playButton.addEventListener("click", () => {
    if (tooSmall) return;
    if (stuckSince === null) stuckSince = Date.now();  // until it plays, it is stuck
    video.play().catch(() => {});  // a failure arrives as an error event
  });
  video.addEventListener("play", () => {
    if (document.activeElement === playButton) firstQuestion.focus();  // a disabled button would drop the focus
    playButton.disabled = true;
    sendEvent("play");
  });
  video.addEventListener("playing", progressing);
  video.addEventListener("waiting", () => stuck("waiting"));
  video.addEventListener("stalled", () => { if (!video.paused) stuck("stalled"); });
  video.addEventListener("error", failed);
  const sources = video.querySelectorAll("source");
  if (sources.length) sources[sources.length - 1].addEventListener("error", failed);  // every source failed
  setInterval(() => {
    if (stuckSince === null || reported) return;
    if (!stallSent && Date.now() - stuckSince > STALL_REPORT_MS) stuck("stalled");  // no data, no waiting event
    if (stallAckedAt !== null && Date.now() - stallAckedAt >= maxStallMs) reportProblem("stalled");
  }, 250);
  let rateReported = false;  // once per page: an extension may fight the reset many times a second
  video.addEventListener("ratechange", () => {
    if (video.playbackRate !== 1) {
      if (!rateReported) sendEvent("ratechange");
      rateReported = true;
      video.playbackRate = 1;
      video.defaultPlaybackRate = 1;
    }
  });
  video.addEventListener("pause", () => {
    if (video.ended) return;
    playButton.disabled = tooSmall;  // paused by the browser or a background tab: let the participant resume
    sendEvent("pause");
  });
  video.addEventListener("timeupdate", () => {
    if (!video.seeking && video.currentTime > furthest) {
      furthest = video.currentTime;
      progressing();
    }
  });
  video.addEventListener("seeking", () => {
    if (video.currentTime > furthest + 0.25) {
      video.currentTime = furthest;
      sendEvent("seek-blocked");
    }
  });
  async function reportEnded() {
    const result = await sendEvent("ended");
    if (result.status === 200) {
      unlocked = true;
      setEnabled(!tooSmall);
      if (!tooSmall && (firstQuestion.contains(document.activeElement) || document.activeElement === document.body)) {
        firstQuestion.querySelector("input").focus();  // keyboard users answer from here
      }
      document.getElementById("watch-hint").hidden = true;
      warning.hidden = true;
      if (nextClip) window.preloadClip(nextClip);  // while this one is answered: the next page plays it from the cache
    } else if (result.status === 409 && result.data.kind === "loading") {
      await sleep(result.data.wait_s * 1000);  // the server is still sending the clip
      reportEnded();
    } else if (result.status !== 429) {  // at the event limit the retry is already offered
      showProblem(result);
      if (result.status === 409 && result.data.kind === "unwatched") {
        furthest = 0;  // watch it again, from the start
        continueLink.hidden = true;
        if (result.data.retry) offerRetry(result.data.error);
      }
    }
  }

  video.addEventListener("ended", () => {
    playButton.textContent = "Replay";
    playButton.disabled = tooSmall;
    furthest = video.duration;
    if (unlocked) return;
    stuckSince = null;
    reportEnded();
  });

  form.addEventListener("change", () => {
    confirmSame = false;
    warning.hidden = true;
    document.getElementById("submit").textContent = "Next";
  });

  form.addEventListener("submit", async (submitEvent) => {
    submitEvent.preventDefault();
    if (tooSmall) return;
    const data = new FormData(form);
    const body = {
      clip_id: clipId,
      idempotency_key: root.dataset.key,
      most_natural: data.get("most_natural"),
      least_natural: data.get("least_natural"),
      interact: data.get("interact"),
      reason: data.get("reason") || "",
      confirm_same: confirmSame,
    };
    if (root.dataset.policy === "block" && body.most_natural === body.least_natural) {
      warning.textContent = "The most natural and the least natural robot must be different.";
      warning.hidden = false;
      return;
    }
    setEnabled(false);
    status.textContent = "saving…";
    const result = await post(root.dataset.answerUrl, body);
    if (result.status === 200) {
      status.textContent = "saved";
      window.location.assign(result.data.next);
      return;
    }
    showProblem(result);
    if (result.status === 409) {
      status.textContent = "not saved";
      return;  // answered elsewhere or out of order: only moving on helps
    }
    setEnabled(true);
    if (result.status === 422) {
      confirmSame = true;
      document.getElementById("submit").textContent = "Yes, submit anyway";
    }
  });
  checkWindow();
})();
