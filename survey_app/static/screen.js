// The screen check: post the window's size and whether the main pointer is a finger (a script file, as the CSP allows no inline script).
"use strict";
document.getElementById("width").value = window.innerWidth;
document.getElementById("height").value = window.innerHeight;
document.getElementById("pointer").value = window.matchMedia("(pointer: coarse)").matches ? "coarse"
  : window.matchMedia("(pointer: fine)").matches ? "fine" : "none";
document.getElementById("screen-form").submit();
