// The 2AFC study as a jsPsych 8 experiment (translucency study export --format jspsych).
// study.js sets window.TRANSLUCENCY_STUDY; this script picks the participant's HIT, runs consent,
// the browser check, the preload, the instructions and the HIT's trials in page order (as the
// toolkit's runner does), saves the data and shows the completion step.
(function () {
  "use strict";
  var S = window.TRANSLUCENCY_STUDY;
  var ID = new RegExp(S.participant_id_pattern);
  var P = jsPsychModule.ParameterType;

  // 32-bit FNV-1a of a string's UTF-8 bytes: a participant id's seed when the link has none.
  function fnv1a(text) {
    var bytes = new TextEncoder().encode(text);
    var h = 0x811c9dc5;
    for (var i = 0; i < bytes.length; i++) {
      h ^= bytes[i];
      h = Math.imul(h, 0x01000193) >>> 0;
    }
    return h >>> 0;
  }

  // The participant's HIT: ?hit=, else ?seed= (the runner's seed-th participant's HIT), else the
  // id's FNV-1a. Returns {hit_id, seed} or {error}.
  function pickHit(params, participantId) {
    if (params.hit) {
      if (S.hit_ids.indexOf(params.hit) < 0) { return {error: "The HIT in this link (" + params.hit + ") is not part of this study."}; }
      return {hit_id: params.hit, seed: null};
    }
    var seed;
    if (params.seed !== undefined && params.seed !== null && params.seed !== "") {
      if (!/^[0-9]{1,15}$/.test(String(params.seed))) { return {error: "The seed in this link must be a whole number."}; }
      seed = parseInt(params.seed, 10);
    } else {
      seed = fnv1a(participantId);
    }
    return {hit_id: S.hit_ids[seed % S.hit_ids.length], seed: seed};
  }

  // The trial ids a participant with these link parameters answers, in order (tests compare it
  // with the runner's).
  function trialOrder(params) {
    var pid = params.PROLIFIC_PID || params.participant || "";
    var pick = pickHit(params, pid);
    return pick.error ? null : S.hits[pick.hit_id].map(function (t) { return t.trial_id; });
  }

  function randomHex(n) {
    var bytes = new Uint8Array(n);
    crypto.getRandomValues(bytes);
    return Array.prototype.map.call(bytes, function (b) { return ("0" + b.toString(16)).slice(-2); }).join("");
  }

  function escapeHtml(text) {
    return String(text).replace(/[&<>"']/g, function (c) {
      return {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[c];
    });
  }

  // One 2AFC trial, as the runner's trial page: the images stay hidden until all three have
  // decoded, the clock starts on the frame that paints them, F/ArrowLeft or a click on the left
  // candidate answers "a", J/ArrowRight or the right one "b"; earlier presses are ignored.
  function TwoAfcPlugin(jsPsych) { this.jsPsych = jsPsych; }
  TwoAfcPlugin.info = {
    name: "translucency-2afc",
    version: "1.0.0",
    parameters: {
      trial_id: {type: P.STRING, default: undefined},
      reference: {type: P.STRING, default: undefined},
      candidate_a: {type: P.STRING, default: undefined},
      candidate_b: {type: P.STRING, default: undefined},
      number: {type: P.INT, default: 1},
      total: {type: P.INT, default: 1},
    },
    data: {
      task: {type: P.STRING},
      trial_id: {type: P.STRING},
      reference: {type: P.STRING},
      candidate_a: {type: P.STRING},
      candidate_b: {type: P.STRING},
      choice: {type: P.STRING},
      rt: {type: P.INT},
    },
  };
  TwoAfcPlugin.prototype.trial = function (display, trial) {
    var jsPsych = this.jsPsych;
    var img = function (id, stimulus, alt) {
      return '<img class="stimulus" id="' + id + '" alt="' + alt + '" src="images/' + encodeURIComponent(stimulus) + '.png">';
    };
    display.innerHTML =
      '<div class="page">' +
      '<div class="progress" id="progress"><span id="progress-text">Trial ' + trial.number + " of " + trial.total + "</span>" +
      '<div class="bar"><div style="width: ' + (100 * (trial.number - 1) / trial.total).toFixed(1) + '%"></div></div></div>' +
      '<div id="trial-form" data-state="loading" data-trial="' + escapeHtml(trial.trial_id) + '">' +
      '<div id="stage" style="visibility: hidden">' +
      '<div class="reference"><figure>' + img("img-ref", trial.reference, "reference") + "<figcaption>reference</figcaption></figure></div>" +
      '<div class="candidates">' +
      '<button type="button" class="candidate" id="choice-a">' + img("img-a", trial.candidate_a, "left candidate") + "<span>left (F)</span></button>" +
      '<button type="button" class="candidate" id="choice-b">' + img("img-b", trial.candidate_b, "right candidate") + "<span>right (J)</span></button>" +
      "</div></div></div>" +
      '<p class="message" id="too-small" hidden>This window is too small to show both candidates at their full size. ' +
      "Please turn your phone sideways, enlarge the window or use a larger screen; the trial appears as soon as it fits.</p>" +
      '<p class="message" id="load-error" hidden>The images could not be loaded. Please reload the page.</p>' +
      '<p class="hint">Which candidate\'s material looks more similar to the reference? <kbd>F</kbd>/<kbd>&larr;</kbd> left, <kbd>J</kbd>/<kbd>&rarr;</kbd> right.</p>' +
      "</div>";
    var form = display.querySelector("#trial-form");
    var done = false;
    var view;

    function answer(choice) {
      if (done || view.shownAt() === null) { return; }
      done = true;
      var rt = Math.round(performance.now() - view.shownAt());
      display.querySelector("#choice-" + choice).classList.add("picked");
      document.removeEventListener("keydown", onKey);
      view.stop();
      display.innerHTML = "";
      jsPsych.finishTrial({
        task: S.task,
        trial_id: trial.trial_id,
        reference: trial.reference,
        candidate_a: trial.candidate_a,
        candidate_b: trial.candidate_b,
        choice: choice,
        rt: rt,
      });
    }
    function onKey(ev) {
      var choice = TranslucencyStage.keyChoice(ev);
      if (choice) { ev.preventDefault(); answer(choice); }
    }
    display.querySelector("#choice-a").addEventListener("click", function () { answer("a"); });
    display.querySelector("#choice-b").addEventListener("click", function () { answer("b"); });
    document.addEventListener("keydown", onKey);
    view = TranslucencyStage.start({
      form: form,
      stage: display.querySelector("#stage"),
      images: Array.prototype.slice.call(display.querySelectorAll("img.stimulus")),
      tooSmall: display.querySelector("#too-small"),
      loadError: display.querySelector("#load-error"),
      native: S.image_display === "native",
    });
  };

  function message(text) {
    document.body.innerHTML = '<main class="page"><p class="message" id="message">' + escapeHtml(text) + "</p></main>";
  }

  function linkParams() {
    var params = {};
    new URLSearchParams(window.location.search).forEach(function (v, k) { params[k] = v; });
    if (window.jatos && jatos.urlQueryParameters) {
      Object.keys(jatos.urlQueryParameters).forEach(function (k) { params[k] = String(jatos.urlQueryParameters[k]); });
    }
    return params;
  }

  function save(jsPsych, participantId) {
    var json = jsPsych.data.get().json();
    if (S.save.mode === "local") {
      jsPsych.data.get().localSave("json", "translucency-" + S.study + "-" + participantId + ".json");
      return Promise.resolve();
    }
    if (S.save.mode === "jatos") { return jatos.submitResultData(json); }
    return fetch(S.save.url, {method: "POST", headers: {"Content-Type": "application/json"}, body: json}).then(function (r) {
      if (!r.ok) { throw new Error("HTTP " + r.status); }
    });
  }

  function complete(code, total) {
    var link = S.completion.url ? S.completion.url.replace("{code}", encodeURIComponent(code)) : null;
    var redirect = S.completion.code ? link : null;
    document.body.innerHTML =
      '<main class="page"><h1>Thank you!</h1><p>You have answered all ' + total + " trials.</p>" +
      '<p>Your completion code is <strong id="completion-code">' + escapeHtml(code) + "</strong>. " +
      (redirect ? "You are being taken back to the study platform, which receives the code itself." : "Copy it into the study platform to finish.") +
      "</p>" + (link ? '<p><a class="button" id="completion-link" href="' + escapeHtml(link) + '">Return to the study platform</a></p>' : "") +
      "</main>";
    document.body.dataset.state = "complete";
    if (S.save.mode === "jatos") {
      if (redirect) { setTimeout(function () { jatos.endStudyAndRedirect(redirect, true); }, 3000); }
      else { jatos.endStudyAjax(true); }
    } else if (redirect) {
      setTimeout(function () { window.location.href = redirect; }, 3000);
    }
  }

  function saveThenComplete(jsPsych, participantId, code, total) {
    document.body.innerHTML = '<main class="page"><p class="message" id="saving">Saving your answers&hellip;</p></main>';
    save(jsPsych, participantId).then(function () { complete(code, total); }, function (err) {
      document.body.innerHTML =
        '<main class="page"><p class="message" id="save-error">Your answers could not be sent (' + escapeHtml(err.message || err) +
        "). Please check your connection and try again; do not close this page.</p>" +
        '<p><button type="button" id="retry">Try again</button></p></main>';
      document.getElementById("retry").addEventListener("click", function () {
        saveThenComplete(jsPsych, participantId, code, total);
      });
    });
  }

  function run() {
    var params = linkParams();
    var participantId = params.PROLIFIC_PID || params.participant || "P" + randomHex(6);
    if (!ID.test(participantId)) { message("The participant id in this link is not valid (letters, digits, . _ - only)."); return; }
    var prolific = {study_id: params.STUDY_ID || "", session_id: params.SESSION_ID || ""};
    for (var key in prolific) {
      if (prolific[key] && !ID.test(prolific[key])) { message("The " + key.toUpperCase() + " in this link is not valid (letters, digits, . _ - only)."); return; }
    }
    var pick = pickHit(params, participantId);
    if (pick.error) { message(pick.error); return; }
    var trials = S.hits[pick.hit_id];
    var code = S.completion.code || randomHex(4).toUpperCase();
    var jsPsych = initJsPsych({});
    jsPsych.data.addProperties({
      data_format: S.data_format,
      study: S.study,
      participant_id: participantId,
      study_id: prolific.study_id,
      session_id: prolific.session_id,
      hit_id: pick.hit_id,
      seed: pick.seed,
      completion_code: code,
    });
    var minutes = Math.max(1, Math.round(trials.length * 4 / 60));
    var timeline = [];
    timeline.push({
      type: jsPsychHtmlButtonResponse,
      stimulus:
        '<div class="text"><h1>Material similarity study</h1>' +
        "<p>We are studying how people perceive translucent materials such as wax, marble, jade or skin. You will see " +
        trials.length + " sets of three images. In each, pick which of the two lower images looks more similar to the upper one. " +
        "It takes about " + minutes + " minute" + (minutes !== 1 ? "s" : "") + ".</p>" +
        "<p>We record your answers, how long each took, the participant id given in your link (" + escapeHtml(participantId) +
        "), the size of your window and screen and your browser's name and version (so that we know how the images were shown). " +
        "We record nothing else about you. Taking part is voluntary and you may stop at any time by closing this page.</p></div>",
      choices: ["I have read the above and agree to take part"],
      save_trial_parameters: {stimulus: false},  // the text is the export's, not data (and keeps the POST small)
      data: {task: "consent"},
    });
    timeline.push({
      type: jsPsychBrowserCheck,
      features: ["width", "height", "browser", "browser_version", "mobile", "os", "fullscreen"],
      // the window must show the reference above both candidates at their native size (the
      // runner's trial page's rule); the trial checks it again if the window shrinks later
      minimum_width: function () { return Math.ceil(2 * S.image_width / (window.devicePixelRatio || 1) + 100); },
      minimum_height: function () { return Math.ceil(2 * S.image_height / (window.devicePixelRatio || 1) + 190); },
      data: {task: "browser-check"},
      on_finish: function (data) {
        data.device_pixel_ratio = window.devicePixelRatio || 1;
        data.screen_w = Math.round(window.screen.width);
        data.screen_h = Math.round(window.screen.height);
        data.user_agent = navigator.userAgent;
      },
    });
    var images = [];
    trials.forEach(function (t) {
      [t.reference, t.candidate_a, t.candidate_b].forEach(function (s) {
        var src = "images/" + encodeURIComponent(s) + ".png";
        if (images.indexOf(src) < 0) { images.push(src); }
      });
    });
    timeline.push({
      type: jsPsychPreload,
      images: images,
      message: "<p>Loading the images&hellip;</p>",
      error_message: "<p>The images could not be loaded. Please reload the page.</p>",
      data: {task: "preload"},
    });
    timeline.push({
      type: jsPsychHtmlButtonResponse,
      stimulus:
        '<div class="text"><h1>Instructions</h1>' +
        "<p>Each screen shows a <b>reference</b> image on top and two <b>candidates</b> below it. Choose the candidate whose " +
        "<b>material</b> looks more similar to the reference's: how light passes through it, how it glows, how glossy it is. " +
        "Ignore small differences in noise.</p>" +
        "<p>Press <kbd>F</kbd> or <kbd>&larr;</kbd> for the <b>left</b> candidate and <kbd>J</kbd> or <kbd>&rarr;</kbd> for the " +
        "<b>right</b> one, or click it. Answer at your own pace; there are no right or wrong answers, except on a few check " +
        "trials where one candidate is the reference itself.</p>" +
        "<p>Your answers are sent when you have answered every trial: please do not reload or close this page before the end.</p></div>",
      choices: ["Start"],
      button_html: function (choice) { return '<button class="jspsych-btn" id="start">' + choice + "</button>"; },
      save_trial_parameters: {stimulus: false},
      data: {task: "instructions"},
    });
    trials.forEach(function (t, i) {
      timeline.push({
        type: TwoAfcPlugin,
        trial_id: t.trial_id,
        reference: t.reference,
        candidate_a: t.candidate_a,
        candidate_b: t.candidate_b,
        number: i + 1,
        total: trials.length,
      });
    });
    jsPsych.run(timeline).then(function () {
      // a failed browser check or preload ends the experiment early: its message stays, nothing is sent
      if (jsPsych.data.get().filter({task: S.task}).count() < trials.length) { return; }
      saveThenComplete(jsPsych, participantId, code, trials.length);
    });
  }

  window.translucencyTrialOrder = trialOrder;
  window.translucencyFnv1a = fnv1a;
  if (S.save.mode === "jatos") { jatos.onLoad(run); }
  else if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", run); }
  else { run(); }
})();
