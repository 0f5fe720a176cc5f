// One 2AFC trial: F/ArrowLeft answers "a", J/ArrowRight answers "b" (or click); the form posts once.
// The three images stay hidden until all have decoded; they are then sized (a whole number of
// device pixels per image pixel, never smoothed) and shown together, and the response-time clock
// starts at the frame that paints them. Answers before that are ignored. The next trial's images
// are fetched meanwhile, so they come from the browser's cache.
(function () {
  "use strict";
  var form = document.getElementById("trial-form");
  if (!form) { return; }
  var rt = document.getElementById("rt");
  var stage = document.getElementById("stage");
  var images = Array.prototype.slice.call(form.querySelectorAll("img.stimulus"));
  var shownAt = null;
  var submitted = false;

  function fit() {
    // Largest k with k image pixels per device pixel such that the reference above the two
    // candidates fits the window; "native" display keeps k = 1.
    var w = images[0].naturalWidth, h = images[0].naturalHeight;
    var dpr = window.devicePixelRatio || 1;
    var native = form.dataset.display === "native";
    var spareW = window.innerWidth - 100;           // page padding, gap and candidate borders
    var spareH = window.innerHeight - 190;          // progress bar, captions, hint
    var fitsAt = function (k) { var css = k * w / dpr; return 2 * css <= spareW && 2 * k * h / dpr <= spareH; };
    if (!fitsAt(1)) { return 0; }
    if (native) { return 1; }
    var k = 1;
    while (fitsAt(k + 1) && (k + 1) * w / dpr <= 320) { k += 1; }
    return k;
  }

  function show() {
    var k = fit();
    if (k === 0) {
      stage.hidden = true;
      document.getElementById("too-small").hidden = false;
      form.dataset.state = "too-small";
      return;
    }
    stage.hidden = false;
    document.getElementById("too-small").hidden = true;
    var dpr = window.devicePixelRatio || 1;
    images.forEach(function (img) {
      img.style.width = (k * img.naturalWidth / dpr) + "px";
      img.style.height = (k * img.naturalHeight / dpr) + "px";
    });
    form.dataset.scale = String(k);
    stage.style.visibility = "visible";
    requestAnimationFrame(function (frameTime) {
      if (shownAt === null) { shownAt = frameTime; }  // the frame that first paints the images (performance.now's clock)
      form.dataset.state = "shown";
    });
  }

  Promise.all(images.map(function (img) { return img.decode(); })).then(show, function () {
    document.getElementById("load-error").hidden = false;
    form.dataset.state = "load-error";
  });
  window.addEventListener("resize", function () { if (shownAt !== null || form.dataset.state === "too-small") { show(); } });

  (form.dataset.preload || "").split(" ").filter(Boolean).forEach(function (name) {
    var next = new Image();
    next.src = "/images/" + name;
  });

  form.addEventListener("submit", function (ev) {
    if (submitted || shownAt === null) { ev.preventDefault(); return; }
    submitted = true;
    rt.value = String(Math.round(performance.now() - shownAt));
  });
  function send(choice) {
    if (submitted || shownAt === null) { return; }
    var button = document.getElementById("choice-" + choice);
    button.classList.add("picked");
    if (form.requestSubmit) { form.requestSubmit(button); } else { button.click(); }
  }
  document.addEventListener("keydown", function (ev) {
    if (ev.repeat) { return; }
    var k = ev.key;
    if (k === "f" || k === "F" || k === "ArrowLeft") { ev.preventDefault(); send("a"); }
    else if (k === "j" || k === "J" || k === "ArrowRight") { ev.preventDefault(); send("b"); }
  });
})();
